"""The log -> steady-state dataset converter: which stretches become episodes, that the arrays are the log's
own samples, and that the shipped MLP reads a simulator log's dataset as it reads its own test data."""

from __future__ import annotations

import pathlib
import sys
import time

import lcm
import numpy as np
import pytest
import yaml

from lcm_process_support import private_url, process_group, require_multicast
from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t
from tools.operate.process_group import python_module
from tools.pipeline.datasets import load_dataset
from tools.pipeline.log_to_steady_state import convert, evaluate, run
from tools.pipeline.robot_log import read_robot_log

LCM_LOGGER = pathlib.Path(sys.executable).parent / "lcm-logger"
A, B = (0.0, 0.5, 0.0), (0.2, 0.3, 0.0)
WALL_TIMEOUT_S = 240.0


def _state(sequence: int, command, tape: float = 0.0, status: int = robot_state_t.STATUS_OK) -> robot_state_t:
    """A state whose fields are known functions of its sequence number."""
    state = robot_state_t()
    state.utime, state.sequence, state.status = sequence * 2000, sequence, status
    state.command_operator = list(command)
    state.command_total = [command[0], command[1] + tape, command[2]]
    state.contact_phase = [(sequence % 130) / 130.0] * 4
    state.vBody = [0.001 * sequence, -0.001 * sequence, 0.0]
    state.omegaWorld = [0.0, 0.0, 0.002 * sequence]
    return state


def _synthetic_log(path: pathlib.Path) -> None:
    """2.4 s at A; 0.6 s with a tape; 1.2 s at B with one state lost; 0.4 s in safety fallback; 1.1 s at B."""
    plan = ([(s, A, 0.0, 0) for s in range(1200)] + [(s, A, 0.1, 0) for s in range(1200, 1500)]
            + [(s, B, 0.0, 0) for s in range(1500, 2100) if s != 1800]
            + [(s, B, 0.0, robot_state_t.STATUS_SAFETY_FALLBACK) for s in range(2100, 2300)]
            + [(s, B, 0.0, 0) for s in range(2300, 2850)])
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for sequence, command, tape, status in plan:
        state = _state(sequence, command, tape, status or robot_state_t.STATUS_OK)
        log.write_event(state.utime, channels.ADAPTER_STATE, state.encode())
        if sequence % 7 == 0:  # a lockstep resend of the same state: read once
            log.write_event(state.utime + 1, channels.ADAPTER_STATE, state.encode())
    log.close()


def test_held_untaped_ok_unbroken_stretches_become_whole_episodes(tmp_path: pathlib.Path) -> None:
    _synthetic_log(tmp_path / "synthetic.lcm")
    arrays = convert(read_robot_log(tmp_path / "synthetic.lcm"), episode_s=0.5)
    # A: 2.4 s -> 4 episodes; the taped 0.6 s none; B: 0.6 s before the lost state -> 1, 0.6 s after -> 1;
    # the fallback none; B again: 1.1 s -> 2
    starts = [int(round(t)) for t in arrays["velocity"][:, 0, 1] / 0.001]  # v_x = sequence / 1000
    assert starts == [0, 250, 500, 750, 1500, 1801, 2300, 2550]
    assert arrays["command"].shape == (8, 50, 3) and arrays["time_s"][1] == 0.01  # 100 Hz
    np.testing.assert_array_equal(arrays["episode_command"], [A] * 4 + [B] * 4)
    sequence = np.array(starts)[:, None] + 5 * np.arange(50)
    np.testing.assert_allclose(arrays["velocity"][:, :, 0], 0.002 * sequence)  # omega_z world
    np.testing.assert_allclose(arrays["velocity"][:, :, 2], -0.001 * sequence)  # v_y body
    np.testing.assert_allclose(arrays["contact_phase"][:, :, 3], (sequence % 130) / 130.0)


def test_a_log_without_steady_stretches_is_a_clear_error(tmp_path: pathlib.Path) -> None:
    log = lcm.EventLog(str(tmp_path / "short.lcm"), "w", overwrite=True)
    for sequence in range(100):
        log.write_event(sequence, channels.ADAPTER_STATE, _state(sequence, A).encode())
    log.close()
    with pytest.raises(ValueError, match="no stretch of 10 s"):
        convert(read_robot_log(tmp_path / "short.lcm"))


def _record_held_walk(directory: pathlib.Path, seconds: float) -> pathlib.Path:
    """A lockstep passthrough run holding 0.5 m/s, logged (retried when the logger dropped a state)."""
    timeline, log_path = directory / "held.yaml", directory / "held.lcmlog"
    timeline.write_text(yaml.safe_dump([{"t": 0.0, "command": list(A)}]))
    url = private_url()
    require_multicast(url)
    for _ in range(3):
        with process_group() as group:
            logger = group.start("logger", [str(LCM_LOGGER), "-f", "-l", f"{url}&recv_buf_size=4194304", str(log_path)])
            while not log_path.exists():
                time.sleep(0.05)
            launch = group.start("launch", python_module(
                "tools.operate.launch", "--lcm-url", url, "--timeline", str(timeline), "--mode", "lockstep",
                "--duration", str(seconds), "--policy", "passthrough", "--timeout", str(WALL_TIMEOUT_S)))
            assert launch.wait(WALL_TIMEOUT_S + 10.0) == 0, launch.output[-3000:]
            time.sleep(0.3)
            logger.stop()
        if len(read_robot_log(log_path)) == round(seconds / 0.002):
            return log_path
    raise AssertionError("lcm-logger dropped robot states in 3 runs")


def test_the_shipped_mlp_reads_a_simulator_logs_dataset_as_its_own_test_data(tmp_path: pathlib.Path) -> None:
    """7 s held at 0.5 m/s -> two 3 s episodes. The MLP's per-episode error is near its simulated test set's
    (max 0.057 over 150 test episodes); the same data with v_x and v_y swapped is far off, so the measure
    would see a converter that mixed up fields."""
    log_path = _record_held_walk(tmp_path, 7.0)
    meta = run(logs=[str(log_path)], out=str(tmp_path / "held.npz"), episode_s=3.0, transient_s=2.0,
               evaluate_mlp="adapter/models/mlp_h10.npz")
    dataset = load_dataset(tmp_path / "held.npz")
    assert dataset.arrays["command"].shape == (2, 300, 3) and dataset.meta["episodes_attempted"] == 2
    assert meta["evaluation"]["max_episode_mae"] < 0.06, meta["evaluation"]
    swapped = dict(dataset.arrays, velocity=dataset.arrays["velocity"][:, :, [0, 2, 1]])
    from tools.pipeline.datasets import save_dataset

    save_dataset(tmp_path / "swapped.npz", swapped, dataset.meta)
    assert evaluate(str(tmp_path / "swapped.npz"), "adapter/models/mlp_h10.npz")["max_episode_mae"] > 0.1
