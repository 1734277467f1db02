"""Robot and adapter as two real processes over udpm (ttl=0) in lockstep, with an operator timeline."""

from __future__ import annotations

from lcm_process_support import (adapter_argv, private_url, process_group, require_multicast, robot_argv,
                                 timeline_argv)
from robot_sim.robot_loop_stats import parse_summary

DURATION_S = 10.0
TICKS_PER_ANSWER = 10  # 20 ms adapter period at 2 ms control ticks
ROBOT_WALL_TIMEOUT_S = 180.0  # generous for a loaded 2-core machine; typically about 10 s
FINAL_COMMAND = [0.0, 0.3, 0.0]  # last entry of config/timelines/short_walk.yaml
SPEED_TOLERANCE_MPS = 0.2


def test_lockstep_every_state_answered_and_the_timeline_walked() -> None:
    url = private_url()
    require_multicast(url)
    with process_group() as group:
        adapter = group.start("adapter", adapter_argv(url, "--sync-operator"))
        group.start("operator", timeline_argv(url))
        robot = group.start("robot", robot_argv(url, "lockstep", DURATION_S, "--seed", "3", "--sync-operator"))
        code = robot.wait(ROBOT_WALL_TIMEOUT_S)
        group.stop_all()
    summary = parse_summary(robot.output)
    assert code == 0, robot.output[-3000:]
    assert summary is not None, robot.output[-3000:]
    expected_points = round(DURATION_S / 0.002) // TICKS_PER_ANSWER
    assert summary["ticks"] == round(DURATION_S / 0.002) and not summary["fell"]
    assert summary["lockstep_points"] == expected_points
    assert summary["answered"] == expected_points and summary["misses"] == 0, summary
    assert summary["operator_late"] == 0 and summary["tapes_accepted"] == expected_points
    assert summary["final_command_operator"] == FINAL_COMMAND
    assert abs(summary["final_velocity_body"][0] - FINAL_COMMAND[1]) < SPEED_TOLERANCE_MPS
    assert summary["bad_total"] == 0
    assert adapter.returncode == 0, adapter.output[-2000:]


def test_the_framework_adapts_over_the_wire() -> None:
    """The `mpc` policy with the shipped models, as its own process: every state answered with a tape
    that really moves the command (the robot reports the largest |du| it executed)."""
    url = private_url()
    require_multicast(url)
    duration_s = 4.0
    with process_group() as group:
        adapter = group.start("adapter", adapter_argv(url, "--sync-operator") + ["--policy", "mpc"])
        group.start("operator", timeline_argv(url))
        robot = group.start("robot", robot_argv(url, "lockstep", duration_s, "--seed", "3", "--sync-operator",
                                                "--scenario", "config/scenarios/impulses_fig6.yaml"))
        code = robot.wait(ROBOT_WALL_TIMEOUT_S)
        group.stop_all()
    summary = parse_summary(robot.output)
    assert code == 0 and summary is not None, robot.output[-3000:]
    expected_points = round(duration_s / 0.002) // TICKS_PER_ANSWER
    assert summary["answered"] == expected_points and summary["misses"] == 0, summary
    assert summary["tapes_accepted"] == expected_points and not summary["tape_rejections"]
    assert summary["max_abs_delta_u"] > 0.01, summary  # passthrough would report 0
    assert adapter.returncode == 0, adapter.output[-2000:]
