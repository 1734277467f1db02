"""Robot and adapter as processes with the link emulator between them: loss, delay, duplication and
reordering, with the robot's, adapter's and emulator's counters checked against each other.

Passthrough policy (its tapes are zeros, so the faults, not the policy, decide what the robot does);
the Figure 6 sweep with the framework is ``tools/faults/link_sweep.py``.
"""

from __future__ import annotations

import pathlib
import statistics
from dataclasses import dataclass

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from lcm_process_support import (REPO_ROOT, StateWatcher, adapter_argv, link_argv, private_url, process_group,
                                 require_multicast, robot_argv, timeline_argv)
from lcm_types import channels
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.operate.link_emulator import READY_LINE, adapter_side_url
from tools.operate.link_emulator import parse_summary as parse_link_summary
from tools.operate.process_group import wait_for_line

FAULTS = REPO_ROOT / "config" / "link_faults"
STARTUP_TIMEOUT_S = 30.0
WALL_TIMEOUT_S = 55.0
TICK_S = 0.002
TAPE_STEP_S = 0.02
ROBOT_TO_ADAPTER, ADAPTER_TO_ROBOT = "robot_to_adapter", "adapter_to_robot"


@dataclass
class LinkRun:
    """What one run through the emulator reported."""

    robot_code: int | None
    robot: dict
    adapter: dict
    link: dict
    states: list

    def link_count(self, direction: str, channel: str, counter: str) -> int:
        """One emulator counter (0 when the channel never crossed)."""
        return self.link["counts"][direction].get(channel, {}).get(counter, 0)


def _run(fault_file: pathlib.Path | str, mode: str, duration_s: float, profile: str | None = None) -> LinkRun:
    """Link, adapter (adapter side), timeline and robot (robot side), a state watcher on the robot side."""
    robot_url = private_url()
    require_multicast(robot_url)
    adapter_url = adapter_side_url(robot_url)
    profile_args = ("--config", profile) if profile else ()
    watcher = StateWatcher(robot_url)
    try:
        with process_group() as group:
            link = group.start("link", link_argv(robot_url, adapter_url, str(fault_file)))
            assert wait_for_line(link, READY_LINE, STARTUP_TIMEOUT_S), link.output
            adapter = group.start("adapter", adapter_argv(adapter_url, *profile_args))
            assert wait_for_line(adapter, "waiting for robot states", STARTUP_TIMEOUT_S), adapter.output
            group.start("operator", timeline_argv(robot_url))
            robot = group.start("robot", robot_argv(robot_url, mode, duration_s, *profile_args))
            code = robot.wait(WALL_TIMEOUT_S)
            group.stop_all()
    finally:
        watcher.close()
    summaries = (parse_robot_summary(robot.output), parse_adapter_summary(adapter.output),
                 parse_link_summary(link.output))
    assert all(summary is not None for summary in summaries), robot.output[-2000:] + link.output[-2000:]
    return LinkRun(code, *summaries, watcher.states)


def _walked(run: LinkRun, duration_s: float) -> None:
    """The robot ran the whole time without falling."""
    assert run.robot_code == 0 and not run.robot["fell"], run.robot
    assert run.robot["ticks"] == round(duration_s / TICK_S)


def test_lockstep_with_20_percent_loss_both_ways_resends_and_counts_misses(tmp_path: pathlib.Path) -> None:
    """Every lost state or tape at a lockstep point costs a resend; four lost in a row cost a miss."""
    profile = tmp_path / "fast_timeout.yaml"
    profile.write_text("robot_process: {lockstep_timeout_s: 0.05}\n")  # 4 attempts of 50 ms per point
    duration_s = 8.0
    run = _run(FAULTS / "loss20.yaml", "lockstep", duration_s, str(profile))
    _walked(run, duration_s)
    robot = run.robot
    dropped_states = run.link_count(ROBOT_TO_ADAPTER, channels.ADAPTER_STATE, "dropped")
    dropped_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "dropped")
    sent_states = run.link_count(ROBOT_TO_ADAPTER, channels.ADAPTER_STATE, "received")
    assert 0.15 < dropped_states / sent_states < 0.25, run.link
    assert robot["resends"] > 0 and robot["misses"] > 0, robot
    assert robot["answered"] + robot["misses"] == robot["lockstep_points"] == round(duration_s / TAPE_STEP_S)
    assert robot["resends"] <= dropped_states + dropped_tapes  # every resend follows a loss
    assert robot["resends"] >= 3 * (robot["misses"] - robot["lockstep_points"] // 100)  # 3 resends before a miss
    relayed_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "relayed")
    print(f"lockstep loss 20 %: dropped states {dropped_states}/{sent_states}, dropped tapes {dropped_tapes}, "
          f"resends {robot['resends']}, misses {robot['misses']}/{robot['lockstep_points']}, wall {robot['wall_s']} s")
    assert robot["received"][channels.ADAPTER_TAPE] <= relayed_tapes
    assert robot["tapes_accepted"] + robot["tape_duplicates"] >= 0.98 * relayed_tapes


def test_realtime_with_20_percent_loss_both_ways_keeps_walking() -> None:
    """Lost states show as sequence gaps at the adapter; lost tapes leave the previous one playing."""
    duration_s = 8.0
    run = _run(FAULTS / "loss20.yaml", "realtime", duration_s)
    _walked(run, duration_s)
    dropped_states = run.link_count(ROBOT_TO_ADAPTER, channels.ADAPTER_STATE, "dropped")
    assert abs(run.adapter["sequence_gaps"] - dropped_states) <= 0.05 * dropped_states + 5, run.adapter
    sent_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "received")
    relayed_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "relayed")
    print(f"realtime loss 20 %: dropped states {dropped_states}, adapter sequence gaps {run.adapter['sequence_gaps']}, "
          f"tapes sent {sent_tapes}, relayed {relayed_tapes}, accepted {run.robot['tapes_accepted']}")
    assert 0.7 * sent_tapes < run.robot["tapes_accepted"] <= relayed_tapes
    assert run.robot["tape_ticks"] > 0.9 * run.robot["ticks"]  # a 200 ms tape outlives a lost one


def test_tapes_40_ms_late_are_played_from_the_step_robot_time_has_reached() -> None:
    """The mux picks step (now - answers_utime) // 20 ms: with 40 ms added each tape starts at step 2."""
    duration_s = 6.0
    run = _run(FAULTS / "delay40.yaml", "realtime", duration_s)
    _walked(run, duration_s)
    first_step: dict[int, int] = {}
    for state in run.states:
        if state.tape_sequence >= 0 and state.tape_sequence not in first_step:
            first_step[state.tape_sequence] = state.tape_step
    steps = list(first_step.values())
    print(f"delay 40 ms: first played step of {len(steps)} tapes: "
          f"{ {step: steps.count(step) for step in sorted(set(steps))} }, round trip p50 {run.robot['roundtrip_ms_p50']}")
    assert len(steps) > 100 and statistics.median(steps) == 2, steps
    # A loaded host adds its own lateness on top of the 40 ms, so some tapes start a step later. A host
    # stall longer than the added delay holds the robot's clock while the link's wall-clock delay runs
    # out, so a rare tape lands in the tick it answers (step 0): seen 1 in 297 on a host at load 6-8.
    assert sum(step in (2, 3) for step in steps) >= 0.75 * len(steps), steps
    assert sum(step == 0 for step in steps) <= 0.02 * len(steps), steps
    assert run.robot["roundtrip_ms_p50"] >= 40.0, run.robot  # the added delay is a floor; the host adds the rest
    assert run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "delayed") == \
        run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "relayed")


def test_duplicated_and_reordered_messages_are_recognised_and_counted() -> None:
    """Overtaken tapes are stale, duplicated ones ignored; overtaken states are out of order at the adapter."""
    duration_s = 6.0
    run = _run(FAULTS / "shuffle.yaml", "realtime", duration_s)
    _walked(run, duration_s)
    reordered_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "reordered")
    duplicated_tapes = run.link_count(ADAPTER_TO_ROBOT, channels.ADAPTER_TAPE, "duplicated")
    stale = run.robot["tape_rejections"].get("stale", 0)
    # An overtaken tape is refused: stale, or a duplicate when the overtaken copy was a link duplicate or an
    # adapter repeat (same sequence). Which copies those were is not counted, so the bound takes all duplicates.
    assert reordered_tapes > 0 and stale > 0, (run.robot, run.link)
    assert stale <= reordered_tapes + 2, (run.robot, run.link)
    assert reordered_tapes <= stale + run.robot["tape_duplicates"] + 2, (run.robot, run.link)
    assert 0 < run.robot["tape_duplicates"] <= duplicated_tapes + run.adapter["repeats"]
    reordered_states = run.link_count(ROBOT_TO_ADAPTER, channels.ADAPTER_STATE, "reordered")
    duplicated_states = run.link_count(ROBOT_TO_ADAPTER, channels.ADAPTER_STATE, "duplicated")
    print(f"shuffle: tapes reordered {reordered_tapes} / stale {stale}, duplicated {duplicated_tapes} / robot "
          f"duplicates {run.robot['tape_duplicates']}; states reordered {reordered_states}, duplicated "
          f"{duplicated_states} / adapter out of order {run.adapter['out_of_order']}, repeats {run.adapter['repeats']}")
    assert reordered_states > 0 and duplicated_states > 0
    assert run.adapter["out_of_order"] >= reordered_states  # and most duplicates of unanswered states
    assert run.adapter["out_of_order"] <= reordered_states + duplicated_states
    assert run.robot["bad_messages"].get(channels.ADAPTER_TAPE, {}).get("rejected_stale", 0) == stale
