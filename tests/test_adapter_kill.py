"""Killing the adapter mid-run leaves the robot walking on the operator command (the tape expires);
a restarted adapter resumes adaptation without restarting the robot. Real-time mode, as on hardware."""

from __future__ import annotations

import time

from lcm_process_support import (SHORT_TIMELINE, StateWatcher, adapter_argv, private_url, process_group,
                                 require_multicast, robot_argv, timeline_argv)
from lcm_types.cheetah_lcm import robot_state_t
from realtime_runs import KILLS_RUN_S
from robot_sim.robot_loop_stats import parse_summary
from tools.operate.operator_timeline import load_timeline

DURATION_S = 6.0
KILL_AT_S = 1.5  # robot time at which the adapter is killed
RESTART_AT_S = 2.5  # robot time at which a new adapter is started
TAPE_LENGTH_S = 0.2  # passthrough: 10 steps of 20 ms
WALL_TIMEOUT_S = 55.0  # per test
SPEED_TOLERANCE_MPS = 0.25


def _wait_for_robot_time(watcher: StateWatcher, t_s: float, deadline: float) -> None:
    while watcher.latest_time_s < t_s and time.monotonic() < deadline:
        time.sleep(0.02)
    assert watcher.latest_time_s >= t_s, "robot states stopped arriving"


def _playing(flags: int) -> bool:
    return bool(flags & robot_state_t.FLAG_TAPE_PLAYING)


def _expired(flags: int) -> bool:
    return bool(flags & robot_state_t.FLAG_TAPE_EXPIRED)


def test_robot_survives_adapter_kill_and_resumes_with_a_new_adapter() -> None:
    url = private_url()
    require_multicast(url)
    watcher = StateWatcher(url)
    deadline = time.monotonic() + WALL_TIMEOUT_S
    try:
        with process_group() as group:
            first = group.start("adapter", adapter_argv(url))
            group.start("operator", timeline_argv(url))
            robot = group.start("robot", robot_argv(url, "realtime", DURATION_S))
            _wait_for_robot_time(watcher, KILL_AT_S, deadline)
            first.process.kill()
            killed_at_s = watcher.latest_time_s
            _wait_for_robot_time(watcher, RESTART_AT_S, deadline)
            group.start("adapter_again", adapter_argv(url))
            code = robot.wait(max(1.0, deadline - time.monotonic()))
    finally:
        watcher.close()
    summary = parse_summary(robot.output)
    assert code == 0 and summary is not None and not summary["fell"], robot.output[-3000:]
    states = watcher.states
    before = [s for s in states if 0.5 < s.utime * 1e-6 < KILL_AT_S - 0.1]
    gap = [s for s in states if killed_at_s + TAPE_LENGTH_S + 0.1 < s.utime * 1e-6 < RESTART_AT_S]
    after = [s for s in states if s.utime * 1e-6 > RESTART_AT_S]
    assert before and all(_playing(s.flags) for s in before[-20:])
    assert gap and not any(_playing(s.flags) for s in gap)
    assert all(s.flags & robot_state_t.FLAG_TAPE_EXPIRED and s.command_total == s.command_operator for s in gap)
    timeline = load_timeline(SHORT_TIMELINE)
    commanded = timeline.at(gap[-1].utime * 1e-6)[0][1]
    assert abs(gap[-1].velocity_body_x - commanded) < SPEED_TOLERANCE_MPS  # walking on u alone
    assert any(_playing(s.flags) for s in after), "tapes were not played again after the restart"
    assert summary["tape_expirations"] >= 1 and summary["ticks"] == round(DURATION_S / 0.002)


def test_adapter_killed_every_3_s_for_30_s_never_makes_the_robot_fall(repeated_kill_run) -> None:
    """SIGKILL the adapter every 3 s of robot time and start a new one at once: each kill that found a
    tape playing costs one expiration, the robot walks on u alone until the next adapter answers. The run
    (tests/realtime_runs.py) goes on beside the other tests of its group; this test waits for it."""
    run = repeated_kill_run.result()
    code, states, kill_times = run.code, run.states, run.kill_times_s
    summary = parse_summary(run.output)
    assert code == 0 and summary is not None and not summary["fell"], run.output[-3000:]
    assert summary["ticks"] == round(KILLS_RUN_S / 0.002)
    playing_at_kill = sum(any(_playing(s.flags) for s in states if k - 0.1 < s.utime * 1e-6 <= k) for k in kill_times)
    print(f"{len(kill_times)} kills, {playing_at_kill} with a tape playing, {summary['tape_expirations']} "
          f"expirations, {summary['expired_ticks']} ticks on u alone")
    assert playing_at_kill >= len(kill_times) // 2, "the restarted adapters never got going"
    # A kill costs an expiration only when the new adapter's first answer comes after the old tape
    # ran out (200 ms): on a quiet host a restart can be faster. Every expiration is counted: the
    # robot's count matches the expirations seen on the wire, and none happens without a kill.
    seen = sum(_expired(b.flags) and not _expired(a.flags) for a, b in zip(states, states[1:]))
    assert abs(seen - summary["tape_expirations"]) <= 1, (seen, summary["tape_expirations"])
    assert 1 <= summary["tape_expirations"] <= len(kill_times) + 1
    assert summary["expired_ticks"] > 0
