"""The robot process as a console tool: a short fast run, a bad config, a clean stop on SIGINT."""

from __future__ import annotations

import pathlib
import signal
import subprocess

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, process_group, require_multicast, robot_argv
from robot_sim.robot_loop_stats import parse_summary
from tools.operate.process_group import wait_for_line

WALL_TIMEOUT_S = 60.0


def test_fast_run_alone_walks_and_reports() -> None:
    url = private_url()
    require_multicast(url)
    result = subprocess.run(robot_argv(url, "fast", 1.0, "--ground-truth"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    summary = parse_summary(result.stdout)
    assert result.returncode == 0 and summary is not None, result.stdout[-2000:] + result.stderr[-2000:]
    assert summary["ticks"] == 500 and summary["mode"] == "fast" and summary["lockstep_points"] == 0
    assert "recv_buf_size" in result.stdout  # faster than real time: bigger receive buffer
    assert "no operator command arrived: trotted in place" in result.stdout  # not "walked"


def test_bad_scenario_is_a_start_up_failure() -> None:
    result = subprocess.run(robot_argv("memq://", "fast", 1.0, "--scenario", "no/such/file.yaml"), cwd=REPO_ROOT,
                            env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 2 and "config file not found" in result.stdout


def test_sigint_stops_a_realtime_run_cleanly() -> None:
    url = private_url()
    require_multicast(url)
    with process_group() as group:
        robot = group.start("robot", robot_argv(url, "realtime", 60.0))
        assert wait_for_line(robot, "stood up", WALL_TIMEOUT_S), robot.output
        assert wait_for_line(robot, "t=  0.00 s", WALL_TIMEOUT_S), robot.output  # the loop has started ticking
        robot.process.send_signal(signal.SIGINT)
        code = robot.wait(10.0)
    summary = parse_summary(robot.output)
    assert code == 0 and "stopped by SIGINT" in robot.output, robot.output[-2000:]
    assert summary["stopped_early"] and 0 < summary["ticks"] < 30_000


def test_a_fall_ends_the_run_with_status_one(tmp_path: pathlib.Path) -> None:
    url = private_url()
    require_multicast(url)
    scenario = tmp_path / "kick.yaml"
    scenario.write_text("disturbances:\n  impulses:\n    - {time_s: 0.5, impulse_ns: [0.0, 40.0, 0.0]}\n")
    result = subprocess.run(robot_argv(url, "fast", 3.0, "--scenario", str(scenario)), cwd=REPO_ROOT,
                            env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    summary = parse_summary(result.stdout)
    assert result.returncode == 1 and "FELL" in result.stdout, result.stdout[-2000:] + result.stderr[-2000:]
    assert summary["fell"] and summary["ticks"] < 1500
