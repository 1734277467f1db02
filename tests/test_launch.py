"""The launcher as a console tool: two short lockstep launches give the same final state; Ctrl-C stops all."""

from __future__ import annotations

import signal
import subprocess

from lcm_process_support import REPO_ROOT, SHORT_TIMELINE, TEST_ENVIRONMENT, private_url, require_multicast
from robot_sim.robot_loop_stats import parse_summary
from tools.process_group import Child, python_module, wait_for_line

DURATION_S = 1.5
WALL_TIMEOUT_S = 90.0


def launch_argv(url: str, *extra: str) -> list[str]:
    return python_module("tools.launch", "--lcm-url", url, "--timeline", SHORT_TIMELINE, "--seed", "5", *extra)


def _launch_once(url: str) -> dict:
    result = subprocess.run(launch_argv(url, "--mode", "lockstep", "--duration", str(DURATION_S)), cwd=REPO_ROOT,
                            env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-3000:]
    for part in ("robot", "adapter", "operator"):
        assert f"[launch] {part} exited with status 0" in result.stdout
    robot_lines = "\n".join(line[len("[robot] "):] for line in result.stdout.splitlines() if line.startswith("[robot] "))
    summary = parse_summary(robot_lines)
    assert summary["misses"] == 0 and summary["answered"] == summary["lockstep_points"] == 75
    return summary


def test_lockstep_launches_are_deterministic() -> None:
    url = private_url()
    require_multicast(url)
    first, second = _launch_once(url), _launch_once(url)
    assert first["final_position"] == second["final_position"]
    assert first["final_velocity_body"] == second["final_velocity_body"]


def test_ctrl_c_stops_every_part() -> None:
    url = private_url()
    require_multicast(url)
    launcher = Child("launch", launch_argv(url, "--mode", "realtime", "--duration", "60"), cwd=REPO_ROOT,
                     env=TEST_ENVIRONMENT)
    try:
        assert wait_for_line(launcher, "[robot] robot: stood up", WALL_TIMEOUT_S), launcher.output
        launcher.process.send_signal(signal.SIGINT)
        code = launcher.wait(30.0)
    finally:
        launcher.stop()
    assert code == 130, launcher.output[-3000:]
    for part in ("robot", "adapter", "operator"):
        assert f"[launch] {part} exited with status 0" in launcher.output
    assert "[robot] robot: stopped by SIGINT" in launcher.output
