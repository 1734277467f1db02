"""The launcher as a console tool: two short lockstep launches give the same final state; the spy sees every
channel of a live launch; Ctrl-C stops all parts."""

from __future__ import annotations

import signal
import subprocess

from lcm_process_support import REPO_ROOT, SHORT_TIMELINE, TEST_ENVIRONMENT, private_url, require_multicast
from lcm_types.channels import ALL_CHANNELS
from robot_sim.robot_loop_stats import parse_summary
from tools.operate.process_group import Child, python_module, wait_for_line

DURATION_S = 1.5
SPY_DURATION_S = 2.0
WALL_TIMEOUT_S = 90.0


def launch_argv(url: str, *extra: str) -> list[str]:
    return python_module("tools.operate.launch", "--lcm-url", url, "--timeline", SHORT_TIMELINE, "--seed", "5", *extra)


def _launch_once(url: str) -> dict:
    result = subprocess.run(launch_argv(url, "--mode", "lockstep", "--duration", str(DURATION_S)), cwd=REPO_ROOT,
                            env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-3000:]
    for part in ("robot", "adapter", "operator"):
        assert f"[launch] {part} exited with status 0" in result.stdout
    prefix = "[robot] "
    robot_lines = "\n".join(line[len(prefix):] for line in result.stdout.splitlines() if line.startswith(prefix))
    summary = parse_summary(robot_lines)
    assert summary["misses"] == 0 and summary["answered"] == summary["lockstep_points"] == 75
    return summary


def test_lockstep_launches_are_deterministic() -> None:
    url = private_url()
    require_multicast(url)
    first, second = _launch_once(url), _launch_once(url)
    assert first["final_position"] == second["final_position"]
    assert first["final_velocity_body"] == second["final_velocity_body"]


def _spy_rates(url: str) -> dict[str, tuple[str, float]]:
    """Run the terminal spy for a moment; channel -> (type, rate Hz) from its final table."""
    result = subprocess.run(python_module("tools.operate.spy", "--lcm-url", url, "--duration", str(SPY_DURATION_S),
                                          "--refresh", "60"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.split("final,", 1)[1].splitlines()]
    return {row[0]: (row[1], float(row[3])) for row in rows if row and row[0] in ALL_CHANNELS}


def test_spy_sees_every_channel_of_a_live_launch_and_ctrl_c_stops_every_part() -> None:
    url = private_url()
    require_multicast(url)
    launcher = Child("launch", launch_argv(url, "--mode", "realtime", "--duration", "60", "--ground-truth"),
                     cwd=REPO_ROOT, env=TEST_ENVIRONMENT)
    try:
        assert wait_for_line(launcher, "[robot] t=  0.00 s", WALL_TIMEOUT_S), launcher.output
        rates = _spy_rates(url)
        launcher.process.send_signal(signal.SIGINT)
        code = launcher.wait(30.0)
    finally:
        launcher.stop()
    assert code == 130, launcher.output[-3000:]
    for part in ("robot", "adapter", "operator"):
        assert f"[launch] {part} exited with status 0" in launcher.output
    assert "[robot] robot: stopped by SIGINT" in launcher.output
    assert set(rates) == set(ALL_CHANNELS), rates
    assert all(rate > 0.0 for _, rate in rates.values()), rates
    assert rates["adapter_state"][0] == "robot_state_t" and rates["adapter_tape"][0] == "command_tape_t"


def test_realtime_scheduling_gives_robot_and_adapter_fifo_on_a_cpu_each_and_is_refused_for_fast() -> None:
    import os

    import pytest

    from tools.operate import launch
    parts = dict(timeline=str(SHORT_TIMELINE), mode="realtime", duration_s=1.0, lcm_url=private_url(),
                 policy="passthrough", policy_config=None, scenario=None, seed=0, profile=None, ground_truth=False,
                 adapter=True)
    plain = launch.part_commands(**parts)
    fifo = launch.part_commands(**parts, realtime_scheduling=True)
    assert "--rt-priority" not in plain["robot"] + plain["adapter"]
    cpus = sorted(os.sched_getaffinity(0))
    for name, priority, cpu in (("robot", "50", cpus[-1]), ("adapter", "40", cpus[0])):
        argv = fifo[name]
        assert argv[argv.index("--rt-priority") + 1] == priority
        assert argv[argv.index("--cpus") + 1] == str(cpu)
    operator = fifo["operator"]  # beside the adapter, above it: a synced lockstep adapter waits for the timeline
    assert operator[operator.index("--rt-priority") + 1] == "45"
    assert operator[operator.index("--cpus") + 1] == str(cpus[0])
    assert "--rt-priority" not in plain["operator"]
    with pytest.raises(SystemExit) as refused:
        launch.main(["--mode", "fast", "--realtime-scheduling", "--lcm-url", private_url()])
    assert refused.value.code == 2
