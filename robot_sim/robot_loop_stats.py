"""Counters of one robot process run and the summary it prints (a JSON line that tests parse)."""

from __future__ import annotations

import array
from dataclasses import dataclass, field
from collections.abc import Sequence
from typing import Any

import numpy as np

from common.summary import parse_summary as common_parse_summary, summary_line
from robot_sim.command_mux import CommandMux, MuxOutput, TapeOutcome
from robot_sim.pacing import PacingStats
from robot_sim.simulation import RobotState

SUMMARY_JSON_PREFIX = "robot summary json: "
MS_PER_S = 1000.0
ROUNDTRIP_TAG = "roundtrip"  # progress-line tag of the recent state -> tape round trips


def percentile_ms(values: Sequence[float], percent: float) -> float | None:
    """Percentile of a list of milliseconds, None when empty."""
    return float(np.percentile(values, percent)) if values else None


@dataclass
class LoopStats:
    """What a robot run counted."""

    ticks: int = 0
    robot_time_s: float = 0.0
    wall_s: float = 0.0
    lockstep_points: int = 0
    answered: int = 0
    misses: int = 0
    consecutive_misses: int = 0
    resends: int = 0
    operator_late: int = 0
    lockstep_wait_s: float = 0.0  # wall time waiting for answers, after the first
    startup_wait_s: float = 0.0  # wall time the first lockstep state waited for the adapter
    tape_ticks: int = 0
    expired_ticks: int = 0
    max_abs_delta_u: float = 0.0
    fell: bool = False
    fall_reason: str | None = None
    stopped_early: bool = False
    safety_fallbacks: int = 0  # times the robot entered safety fallback
    safety_fallback_ticks: int = 0  # ticks run in safety fallback
    operator_timeouts: int = 0  # times the operator watchdog tripped (real time only)
    operator_timeout_ticks: int = 0  # ticks run with the watchdog tripped
    operator_longest_silence_s: float = 0.0  # longest robot time between two operator commands
    roundtrip_ms: array.array = field(default_factory=lambda: array.array("d"))  # 8 bytes a value, kept all run
    pacing: PacingStats = field(default_factory=PacingStats)
    final_state: RobotState | None = None
    tapes_accepted: int = 0
    tape_rejections: dict[str, int] = field(default_factory=dict)
    tape_duplicates: int = 0  # the same tape again (answer to a resent or duplicated state): ignored
    tape_expirations: int = 0
    bad_messages: dict[str, dict[str, int]] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)

    def count_tick(self, playback: MuxOutput, state: RobotState) -> None:
        """Count one published tick."""
        self.ticks += 1
        self.tape_ticks += playback.tape_playing
        self.expired_ticks += playback.tape_expired
        wz, vx, vy = playback.delta_u.tolist()  # the max of the same values in the same order, without a generator
        self.max_abs_delta_u = max(self.max_abs_delta_u, abs(wz), abs(vx), abs(vy))
        self.final_state = state

    def finish(self, mux: CommandMux, link: Any) -> None:
        """Copy the mux's and the link's counters at the end of the run."""
        self.tapes_accepted = mux.outcomes[TapeOutcome.ACCEPTED]
        self.tape_rejections = mux.rejection_counts()
        self.tape_duplicates = mux.outcomes[TapeOutcome.DUPLICATE]
        self.tape_expirations = mux.expirations
        self.bad_messages = link.bad_input.by_channel()
        self.received = dict(link.received)

    def as_dict(self, mode_name: str) -> dict[str, Any]:
        """The summary as plain JSON-able values."""
        final = self.final_state
        return {
            "mode": mode_name, "ticks": self.ticks, "robot_time_s": round(self.robot_time_s, 6),
            "wall_s": round(self.wall_s, 3),
            "realtime_factor": round(self.robot_time_s / self.wall_s, 3) if self.wall_s > 0 else None,
            "overruns": self.pacing.overruns, "dropped_ticks": self.pacing.dropped_ticks,
            "worst_lateness_ms": round(self.pacing.worst_lateness_s * MS_PER_S, 3),
            "runtime_overruns": self.pacing.runtime_overruns, "late_events": self.pacing.late_events,
            "worst_tick_runtime_ms": round(self.pacing.worst_runtime_s * MS_PER_S, 3),
            "lockstep_points": self.lockstep_points, "answered": self.answered, "misses": self.misses,
            "resends": self.resends, "operator_late": self.operator_late,
            "lockstep_wait_s": round(self.lockstep_wait_s, 3), "startup_wait_s": round(self.startup_wait_s, 3),
            "tapes_accepted": self.tapes_accepted, "tape_rejections": self.tape_rejections,
            "tape_duplicates": self.tape_duplicates,
            "tape_expirations": self.tape_expirations, "tape_ticks": self.tape_ticks,
            "expired_ticks": self.expired_ticks, "max_abs_delta_u": self.max_abs_delta_u,
            "roundtrip_count": len(self.roundtrip_ms),
            "roundtrip_ms_p50": percentile_ms(self.roundtrip_ms, 50),
            "roundtrip_ms_p99": percentile_ms(self.roundtrip_ms, 99),
            "bad_messages": self.bad_messages, "bad_total": sum(sum(k.values()) for k in self.bad_messages.values()),
            "received": self.received, "fell": self.fell, "fall_reason": self.fall_reason,
            "stopped_early": self.stopped_early, "safety_fallbacks": self.safety_fallbacks,
            "safety_fallback_ticks": self.safety_fallback_ticks,
            "operator_timeouts": self.operator_timeouts, "operator_timeout_ticks": self.operator_timeout_ticks,
            "operator_longest_silence_s": round(self.operator_longest_silence_s, 6),
            "final_position": final.estimate.position.tolist() if final else None,
            "final_velocity_body": final.estimate.velocity_body.tolist() if final else None,
            "final_command_operator": final.command_operator.tolist() if final else None,
        }

    def report(self, mode_name: str) -> str:
        """Human summary lines followed by the JSON line."""
        summary = self.as_dict(mode_name)
        lines = [
            f"robot summary: {summary['ticks']} ticks, {summary['robot_time_s']:.3f} s robot time in "
            f"{summary['wall_s']:.2f} s wall ({summary['realtime_factor']}x), mode {mode_name}",
            f"  overruns {summary['overruns']}, dropped ticks {summary['dropped_ticks']}, "
            f"worst lateness {summary['worst_lateness_ms']} ms; {summary['late_events']} late events, "
            f"{summary['runtime_overruns']} ticks whose own compute overran (worst "
            f"{summary['worst_tick_runtime_ms']} ms)",
            f"  lockstep points {summary['lockstep_points']}, answered {summary['answered']}, misses "
            f"{summary['misses']}, resends {summary['resends']}, operator late {summary['operator_late']}",
            f"  tapes accepted {summary['tapes_accepted']}, rejected {summary['tape_rejections']}, expirations "
            f"{summary['tape_expirations']}; bad messages {summary['bad_total']} {summary['bad_messages']}",
            f"  {_outcome(summary)}",
            summary_line(SUMMARY_JSON_PREFIX, summary),
        ]
        return "\n".join(lines)


def progress_line(state: RobotState, playback: MuxOutput, roundtrip_ms: Sequence[float] = ()) -> str:
    """One line on the robot's progress: time, command, body velocity, tape, status, recent round trips."""
    velocity = state.estimate.velocity_body
    tape = f"tape {playback.tape_sequence}" if playback.tape_playing else (
        "tape expired" if playback.tape_expired else "no tape")
    command = ", ".join(f"{value:+.2f}" for value in state.command_total)
    return (f"t={state.time_s:6.2f} s  u=[{command}]  v_body=[{velocity[0]:+.2f}, {velocity[1]:+.2f}]  {tape}  "
            f"status={state.status.name}{_roundtrip_text(roundtrip_ms)}")


def _roundtrip_text(roundtrip_ms: Sequence[float]) -> str:
    """`` roundtrip p50 X p99 Y ms n N`` for the round trips since the last line, or nothing."""
    if not len(roundtrip_ms):
        return ""
    p50, p99 = np.percentile(roundtrip_ms, (50, 99))
    return f"  {ROUNDTRIP_TAG} p50 {p50:.3f} p99 {p99:.3f} ms n {len(roundtrip_ms)}"


def parse_summary(text: str) -> dict[str, Any] | None:
    """The JSON summary in a robot process's output, or None."""
    return common_parse_summary(text, SUMMARY_JSON_PREFIX)


def _outcome(summary: dict[str, Any]) -> str:
    """The run's outcome in words: a fall, a run that never got an operator command, or a walk."""
    if summary["fell"]:
        return f"FELL: {summary['fall_reason']}"
    if not summary["received"].get("operator_command"):
        return ("no operator command arrived: trotted in place without falling (start python -m tools.operate.teleop or "
                "python -m tools.operate.operator_timeline on the same LCM URL to move it)")
    return "walked without falling"
