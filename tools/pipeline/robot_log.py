"""The robot states of an lcm-logger log as arrays: what the log-to-dataset converters read.

Every ``adapter_state`` message is decoded (``lcm_types.wire``; a bad one is counted, not fatal),
lockstep resends are dropped (same sequence again), and the states are put in sequence order.
A robot restart (the clock going back) starts a new run: ``run`` numbers them.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import lcm
import numpy as np

from lcm_types import channels, wire
from lcm_types.cheetah_lcm import robot_state_t

US_PER_S = 1e6
RESTART_GAP_US = 1_000_000  # the clock going back more than this is a new robot run (adapter's restart_gap_s)


@dataclass(frozen=True)
class RobotLog:
    """One row per robot state, in the robot's order."""

    time_s: np.ndarray  # (n,) robot clock, s
    sequence: np.ndarray  # (n,) robot_state_t.sequence
    run: np.ndarray  # (n,) 0, 1, ... one per robot start seen in the log
    command_operator: np.ndarray  # (n, 3) u [rad/s, m/s, m/s]
    command_total: np.ndarray  # (n, 3) u + du executed
    contact_phase: np.ndarray  # (n, 4) FR, FL, HR, HL
    velocity: np.ndarray  # (n, 3) estimate [omega_z world rad/s, v_x body m/s, v_y body m/s]
    status: np.ndarray  # (n,) robot_state_t.STATUS_*
    bad_messages: int  # adapter_state messages that did not decode

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def ok(self) -> np.ndarray:
        """Rows walking under the base controller (STATUS_OK)."""
        return self.status == robot_state_t.STATUS_OK

    @property
    def delta_u(self) -> np.ndarray:
        """(n, 3) the offset executed on top of the operator's command."""
        return self.command_total - self.command_operator


def _rows(path: pathlib.Path) -> tuple[list[robot_state_t], int]:
    """Decoded states in log order, and how many did not decode."""
    states, bad = [], 0
    event_log = lcm.EventLog(str(path), "r")
    try:
        for event in event_log:
            if event.channel != channels.ADAPTER_STATE:
                continue
            message, _reason = wire.decode_or_none(robot_state_t, event.data)
            if message is None:
                bad += 1
            else:
                states.append(message)
    finally:
        event_log.close()
    return states, bad


def _runs(states: list[robot_state_t]) -> list[list[robot_state_t]]:
    """The states split where the robot clock jumps back (a restart), each run in sequence order, deduplicated."""
    runs: list[dict[int, robot_state_t]] = [{}]
    newest_utime = None
    for state in states:
        if newest_utime is not None and state.utime < newest_utime - RESTART_GAP_US:
            runs.append({})
            newest_utime = None
        runs[-1].setdefault(state.sequence, state)
        newest_utime = state.utime if newest_utime is None else max(newest_utime, state.utime)
    return [[run[sequence] for sequence in sorted(run)] for run in runs if run]


def read_robot_log(path: str | pathlib.Path) -> RobotLog:
    """The robot states of an LCM log; ValueError when the log holds none."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such log (record one with `lcm-logger LOG` during the run)")
    states, bad = _rows(path)
    if not states:
        raise ValueError(f"{path}: no robot states on channel '{channels.ADAPTER_STATE}' ({bad} did not decode); "
                         "log that channel")
    runs = _runs(states)
    ordered = [state for run in runs for state in run]
    run_index = np.concatenate([np.full(len(run), index) for index, run in enumerate(runs)])
    return RobotLog(
        time_s=np.array([state.utime for state in ordered], dtype=float) / US_PER_S,
        sequence=np.array([state.sequence for state in ordered], dtype=np.int64), run=run_index,
        command_operator=np.array([state.command_operator for state in ordered], dtype=float),
        command_total=np.array([state.command_total for state in ordered], dtype=float),
        contact_phase=np.array([state.contact_phase for state in ordered], dtype=float),
        velocity=np.array([[state.omegaWorld[2], state.vBody[0], state.vBody[1]] for state in ordered]),
        status=np.array([state.status for state in ordered], dtype=np.int8), bad_messages=bad)
