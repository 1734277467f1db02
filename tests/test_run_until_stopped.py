"""``--duration 0`` or ``inf`` (and no ``--duration``) runs the robot and the launcher until stopped, and a
SIGTERM or Ctrl-C still ends them cleanly; explicit durations work as before."""

from __future__ import annotations

import argparse
import signal

import pytest

from common.duration import as_argument, parse_duration
from lcm_process_support import REPO_ROOT, SHORT_TIMELINE, TEST_ENVIRONMENT, private_url, require_multicast, robot_argv
from robot_sim import robot_process
from robot_sim.robot_loop_stats import parse_summary
from tools.operate import launch
from tools.operate.process_group import Child, python_module, wait_for_line

WALL_TIMEOUT_S = 120.0
PAST_S = "t=  4.00 s"  # a progress line (every 2 s of robot time): the robot ran past any old default of a few s


@pytest.mark.parametrize("text, seconds", [("0", None), ("inf", None), ("Infinity", None), ("12.5", 12.5),
                                           ("1e-3", 1e-3)])
def test_durations_parse(text: str, seconds: float | None) -> None:
    assert parse_duration(text) == seconds
    assert parse_duration(as_argument(seconds)) == seconds


@pytest.mark.parametrize("text", ["-1", "nan", "ten", ""])
def test_bad_durations_say_what_a_duration_is(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="seconds"):
        parse_duration(text)


def test_the_default_is_until_stopped_on_the_robot_and_the_launcher() -> None:
    assert robot_process.build_parser().parse_args([]).duration is None
    parts = dict(timeline="t.yaml", mode="lockstep", duration_s=None, lcm_url="memq://", policy="passthrough",
                 policy_config=None, scenario=None, seed=0, profile=None, ground_truth=False, adapter=True)
    robot = launch.part_commands(**parts)["robot"]
    assert robot[robot.index("--duration") + 1] == "0"


def test_a_robot_with_duration_inf_runs_until_sigterm_and_stops_cleanly() -> None:
    url = private_url()
    require_multicast(url)
    robot = Child("robot", robot_argv(url, "fast", "inf"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT)
    try:
        assert wait_for_line(robot, PAST_S, WALL_TIMEOUT_S), robot.output[-3000:]
        assert "until stopped" in robot.output
        robot.process.send_signal(signal.SIGTERM)
        code = robot.wait(30.0)
    finally:
        robot.stop()
    summary = parse_summary(robot.output)
    assert code == 0 and "robot: stopped by SIGTERM" in robot.output, robot.output[-3000:]
    assert summary["stopped_early"] and summary["robot_time_s"] >= 4.0 and not summary["fell"]


def test_a_launch_with_duration_0_runs_until_ctrl_c_and_stops_every_part() -> None:
    url = private_url()
    require_multicast(url)
    argv = python_module("tools.operate.launch", "--lcm-url", url, "--timeline", SHORT_TIMELINE, "--mode", "fast",
                         "--no-adapter", "--duration", "0")
    launcher = Child("launch", argv, cwd=REPO_ROOT, env=TEST_ENVIRONMENT)
    try:
        assert wait_for_line(launcher, PAST_S, WALL_TIMEOUT_S), launcher.output[-3000:]
        launcher.process.send_signal(signal.SIGINT)
        code = launcher.wait(30.0)
    finally:
        launcher.stop()
    assert code == launch.EXIT_INTERRUPTED, launcher.output[-3000:]
    for part in ("robot", "operator"):
        assert f"[launch] {part} exited with status 0" in launcher.output, launcher.output[-3000:]
    assert "[robot] robot: stopped by SIGINT" in launcher.output
