"""The scripted kick tapes (eq. 1 over the wire, inside the safety limits) and the log -> DMDc converter, whose
A, B from a lockstep simulator log equal the in-process fit of the same run.

Why equal, and to what tolerance: a lockstep run is deterministic, and the in-process closed loop
(``tools.pipeline.closed_loop``) is that run minus LCM: the same simulation seed, mux, safety checker,
history and policy. Its one difference, the operator command reaching the robot one tick after each
state it answers (zero at tick 0), is reproduced by the in-process schedule. LCM carries the doubles
exactly, so e and du agree bit for bit and the two fits run the same arithmetic on the same rows; the
1e-9 allowed below is slack for nothing but a BLAS that reorders a sum, and the e rows are compared
exactly first.
"""

from __future__ import annotations

import pathlib
import sys
import time

import numpy as np
import pytest
import yaml

from lcm_process_support import private_url, process_group, require_multicast
from robot_sim.safety import SafetyConfig
from tools.operate.process_group import python_module
from tools.pipeline.kick_tapes import POLICY, BoundedKicks, KickTapeConfig, base_command_timeline, build_kick_policy

LCM_LOGGER = pathlib.Path(sys.executable).parent / "lcm-logger"
SEED = 3
CHANGE_S = 5.0  # the timeline's one command change, on the 20 ms grid
DURATION_S = 10.0
TIMELINE = [{"t": 0.0, "command": [0.0, 0.5, 0.0]}, {"t": CHANGE_S, "command": [0.0, 1.0, 0.0]}]
KICKS = {"seed": 7, "settle_s": 1.0, "kick_period_s": 1.5}
CONTROL_DT_US = 2000
WALL_TIMEOUT_S = 240.0
LOGGER_ATTEMPTS = 3
TOLERANCE = 1e-9


def test_bounded_kicks_stay_inside_the_safety_limits_and_keep_their_size() -> None:
    safety = SafetyConfig()
    kicks = BoundedKicks(KickTapeConfig(seed=1), safety)
    samples = np.array([kicks.at(index) for index in range(3000)])  # 60 s on the 20 ms grid
    steps = np.diff(np.vstack([np.zeros(3), samples]), axis=0)
    assert np.all(np.abs(samples) <= 0.9 * np.array(safety.max_delta_u) + 1e-15)
    assert np.all(np.abs(steps) <= 0.9 * np.array(safety.max_delta_u_step) + 1e-15)
    assert np.all(samples[: round(2.0 / 0.02)] == 0.0)  # nothing before the first kick at settle_s
    assert np.abs(samples[:, 1]).max() > 0.3  # v_x kicks of up to 0.4 m/s survive, over two steps
    raw = np.array([kicks.schedule(index * 0.02) for index in range(3000)])
    assert np.abs(raw - samples).max() > 0.0 and np.abs(raw - samples)[:, 0].max() > 0.0  # the bound acted
    scaled = BoundedKicks(KickTapeConfig(seed=1, amplitude_scale=0.25), safety)
    assert np.abs([scaled.at(index) for index in range(3000)]).max() <= 0.25 * 0.5 + 1e-15


def test_the_base_command_timeline_holds_each_base_command() -> None:
    entries = base_command_timeline(30.0)
    assert [entry["t"] for entry in entries] == [30.0 * index for index in range(9)]
    assert entries[-1]["command"] == [0.0, 0.0, 0.0] and len({tuple(e["command"]) for e in entries}) == 8


def test_a_bad_kick_config_key_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown key 'amplitude'"):
        build_kick_policy({"amplitude": 0.5})


def _command_at(t_s: float) -> np.ndarray:
    """The operator command a lockstep robot runs at tick time t: the timeline's at the state one tick before."""
    before_us = round(t_s * 1e6) - CONTROL_DT_US
    if before_us < 0:
        return np.zeros(3)
    return np.array(TIMELINE[1 if before_us >= round(CHANGE_S * 1e6) else 0]["command"], dtype=float)


def _in_process_ticks() -> dict[str, np.ndarray]:
    """The same run in one process: kick tapes through the closed loop's mux, e from the policy's MLP."""
    from adapter.policy import OperatorSwitches
    from robot_sim.scenario import load_scenario
    from robot_sim.simulation import build_simulation
    from tools.pipeline.closed_loop import run_closed_loop

    sim = build_simulation(load_scenario(), SEED)
    sim.reset()
    record, fell = run_closed_loop(sim, build_kick_policy(KICKS), lambda t: (_command_at(t), OperatorSwitches()), DURATION_S)
    assert not fell
    arrays = record.arrays()
    return {"time_s": arrays["time_s"], "sequence": np.arange(len(arrays["time_s"])) * 10,
            "error": np.column_stack([arrays["e_wz"], arrays["e_vx"], arrays["e_vy"]]),
            "delta_u": np.column_stack([arrays["du_wz"], arrays["du_vx"], arrays["du_vy"]]),
            "command": np.column_stack([arrays["u_wz"], arrays["u_vx"], arrays["u_vy"]]),
            "ok": np.ones(len(arrays["time_s"]), dtype=bool)}


def _record_kicked_run(directory: pathlib.Path) -> pathlib.Path:
    """lcm-logger around a lockstep launch: robot, the kick tapes as the adapter, the timeline; every state logged."""
    from tools.pipeline.robot_log import read_robot_log

    timeline, kicks, log_path = directory / "timeline.yaml", directory / "kicks.yaml", directory / "kicked.lcmlog"
    timeline.write_text(yaml.safe_dump(TIMELINE))
    kicks.write_text(yaml.safe_dump(KICKS))
    url = private_url()
    require_multicast(url)
    for _ in range(LOGGER_ATTEMPTS):
        with process_group() as group:
            logger = group.start("logger", [str(LCM_LOGGER), "-f", "-l", f"{url}&recv_buf_size=4194304", str(log_path)])
            while not log_path.exists():
                time.sleep(0.05)
            launch = group.start("launch", python_module(
                "tools.operate.launch", "--lcm-url", url, "--timeline", str(timeline), "--mode", "lockstep",
                "--duration", str(DURATION_S), "--seed", str(SEED), "--policy", POLICY, "--policy-config", str(kicks),
                "--timeout", str(WALL_TIMEOUT_S)))
            assert launch.wait(WALL_TIMEOUT_S + 10.0) == 0, launch.output[-3000:]
            time.sleep(0.3)  # the logger flushes every 100 ms
            logger.stop()
        if list(read_robot_log(log_path).sequence) == list(range(round(DURATION_S / 0.002))):
            return log_path
    raise AssertionError(f"lcm-logger dropped robot states in {LOGGER_ATTEMPTS} runs")


def test_a_dmdc_fit_from_a_simulator_log_equals_the_in_process_fit(tmp_path: pathlib.Path) -> None:
    from tools.pipeline.datasets import load_dataset
    from tools.pipeline.fit_dmdc import fit
    from tools.pipeline.log_to_dmdc import log_ticks, run, segments_from_ticks

    log_path = _record_kicked_run(tmp_path)
    wire, local = log_ticks(log_path, KickTapeConfig.mlp_model, log=lambda _line: None), _in_process_ticks()
    assert len(wire["time_s"]) == len(local["time_s"]) == round(DURATION_S / 0.02)
    # the simulation's clock adds 2 ms steps in floating point, the wire's is whole microseconds
    np.testing.assert_array_equal(np.round(wire["time_s"] * 1e6), np.round(local["time_s"] * 1e6))
    for key in ("command", "delta_u", "error"):
        np.testing.assert_array_equal(wire[key], local[key], err_msg=key)
    assert np.abs(wire["delta_u"]).max() > 0.2  # the kicks played on the robot
    assert np.all(np.abs(wire["delta_u"]) <= 0.9 * np.array(SafetyConfig().max_delta_u) + 1e-15)
    wire_segments, local_segments = segments_from_ticks(wire), segments_from_ticks(local)
    assert [s["time_s"].size for s in wire_segments] == [s["time_s"].size for s in local_segments] == [250, 249]
    (wire_model, wire_metrics, _), (local_model, _, _) = fit(wire_segments), fit(local_segments)
    scale = max(np.abs(local_model.A).max(), np.abs(local_model.B).max())
    np.testing.assert_allclose(wire_model.A, local_model.A, rtol=0.0, atol=TOLERANCE * scale)
    np.testing.assert_allclose(wire_model.B, local_model.B, rtol=0.0, atol=TOLERANCE * scale)
    assert wire_metrics["transitions"] > 250
    metrics = run(logs=[str(log_path)], out=str(tmp_path / "data.npz"), model_out=str(tmp_path / "dmdc.npz"))
    assert metrics["transitions"] == wire_metrics["transitions"]
    assert load_dataset(tmp_path / "data.npz").arrays["error"].shape == (499, 3)  # the zero-command first state is its own segment, dropped


def test_the_sender_writes_the_base_command_timeline_and_keeps_its_policy(tmp_path: pathlib.Path) -> None:
    import subprocess

    from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT
    from tools.operate.operator_timeline import load_timeline

    path = tmp_path / "base.yaml"
    written = subprocess.run(python_module("tools.pipeline.kick_tapes", "--write-timeline", str(path), "--interval",
                                           "20"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True,
                             timeout=WALL_TIMEOUT_S)
    assert written.returncode == 0, written.stderr
    command, _flags = load_timeline(path).at(45.0)  # the third base command, [0, 1.0, 0]
    assert list(command) == [0.0, 1.0, 0.0]
    refused = subprocess.run(python_module("tools.pipeline.kick_tapes", "--policy", "mpc"), cwd=REPO_ROOT,
                             env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert refused.returncode == 2 and "--policy is this tool's own" in refused.stderr


def test_the_shipped_hardware_policy_configs_load() -> None:
    """docs/real_robot.md's first kicks and first MPC: a quarter of the kicks, a 0.1 box, the rest as shipped."""
    from adapter.framework_policy import FrameworkConfig
    from adapter.policy import make_policy
    from lcm_process_support import REPO_ROOT

    def load(name: str) -> dict:
        return yaml.safe_load((REPO_ROOT / "config" / "policies" / name).read_text())

    assert build_kick_policy(load("kicks_first_hardware.yaml")).config.amplitude_scale == 0.25
    mpc = make_policy("mpc", load("hardware_first_mpc.yaml")).config.mpc
    assert mpc.max_offset == (0.1, 0.1, 0.1) and mpc.max_offset_rate == FrameworkConfig().mpc.max_offset_rate
