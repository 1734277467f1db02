"""The robot-side command-line tools, each run briefly as a subprocess."""

import json
import os
import subprocess
import sys

import pytest

from robot_sim.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(*args, timeout=240):
    env = dict(os.environ, PYTHONPATH=ROOT, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_walk_check_prints_a_json_summary_last():
    result = _run("tools.pipeline.walk_check", "--episodes", "2", "--seed", "3", "--duration", "3", "--workers", "2")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["falls"] == 0
    assert 0.0 <= summary["vx_mae"] < 0.2 and {"vy_mae", "wz_mae"} <= summary.keys()


def test_watch_writes_a_plot(tmp_path):
    plot = tmp_path / "watch.png"
    result = _run("tools.operate.watch", "--duration", "2", "--plot", str(plot))
    assert result.returncode == 0, result.stderr
    assert plot.stat().st_size > 10_000
    assert "MAE" in result.stdout


@pytest.mark.parametrize("name", ["water_box", "impulses_fig6", "gravity_fig4"])
def test_shipped_scenarios_load(name):
    scenario = load_scenario(os.path.join(ROOT, "config", "scenarios", f"{name}.yaml"))
    assert scenario.disturbances != load_scenario().disturbances
