"""Log conversion: a log written with lcm.EventLog, and one recorded by lcm-logger."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import lcm
import numpy as np
import pytest

from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t
from tools.operate import gen_lcm_types, log_to_arrays
from common.lcm_url import multicast_self_test

LOCAL_URL = "udpm://239.255.76.67:7667?ttl=0"
LOG_START_US = 1_700_000_000_000_000
STATE_PERIOD_US = 2000
NUM_STATES = 10
LOGGER = gen_lcm_types.LCM_WHEEL_ROOT / "bin" / "lcm-logger"


def _state(sequence: int) -> robot_state_t:
    state = robot_state_t()
    state.utime, state.sequence = sequence * STATE_PERIOD_US, sequence
    state.command_total = [0.1, 1.0 + sequence, 0.0]
    return state


def _write_log(path: pathlib.Path) -> None:
    """States, tapes (one empty), an undecodable state and an unknown channel."""
    event_log = lcm.EventLog(str(path), "w", overwrite=True)
    for sequence in range(NUM_STATES):
        event_log.write_event(LOG_START_US + sequence * STATE_PERIOD_US, channels.ADAPTER_STATE, _state(sequence).encode())
        tape = command_tape_t()
        tape.num_steps = sequence % 3
        tape.delta_u = [(0.5, float(sequence), 0.0)] * tape.num_steps
        event_log.write_event(LOG_START_US + sequence * STATE_PERIOD_US + 1, channels.ADAPTER_TAPE, tape.encode())
    event_log.write_event(LOG_START_US + 10**6, channels.ADAPTER_STATE, b"truncated")
    event_log.write_event(LOG_START_US + 10**6, "someone_elses_channel", b"0123456789")
    event_log.close()


def test_event_log_converts_to_npz_and_csv(tmp_path: pathlib.Path) -> None:
    log_path, npz_path = tmp_path / "run.lcmlog", tmp_path / "run.npz"
    _write_log(log_path)
    result = subprocess.run(
        [sys.executable, "-m", "tools.operate.log_to_arrays", str(log_path), "--out", str(npz_path), "--csv-dir", str(tmp_path),
         "--plot", str(tmp_path / "run.png")],
        cwd=gen_lcm_types.REPO_ROOT, capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert "adapter_state: 10 x robot_state_t, 1 skipped" in result.stdout
    arrays = np.load(npz_path)
    np.testing.assert_array_equal(arrays["adapter_state.sequence"], np.arange(NUM_STATES))
    np.testing.assert_allclose(arrays["adapter_state.command_total"][:, 1], 1.0 + np.arange(NUM_STATES))
    np.testing.assert_allclose(arrays["adapter_state.log_time_s"], np.arange(NUM_STATES) * STATE_PERIOD_US / 1e6)
    np.testing.assert_allclose(arrays["adapter_state.time_s"], arrays["adapter_state.log_time_s"])
    first_steps = arrays["adapter_tape.delta_u_first"]
    assert first_steps.shape == (NUM_STATES, 3) and np.isnan(first_steps[0]).all()
    np.testing.assert_allclose(first_steps[1], [0.5, 1.0, 0.0])
    assert not any(key.startswith("someone_elses_channel") for key in arrays.files)
    header = (tmp_path / "adapter_state.csv").read_text().splitlines()[0].split(",")
    assert "command_total_1" in header and "quat_3" in header
    assert (tmp_path / "run.png").stat().st_size > 10_000


def test_lcm_logger_recording_converts(tmp_path: pathlib.Path) -> None:
    ok, message = multicast_self_test(LOCAL_URL)
    if not ok:
        pytest.skip(f"UDP multicast does not work on this host: {message}")
    log_path, channel = tmp_path / "live.lcmlog", f"logger_test_{os.getpid()}"
    logger = subprocess.Popen(
        [str(LOGGER), f"--lcm-url={LOCAL_URL}", f"--channel={channel}", "--flush-interval=20", "--quiet", str(log_path)]
    )
    try:
        published = _publish_until_logged(log_path, channel, timeout_s=10.0)
        logger.send_signal(signal.SIGINT)
        logger.wait(timeout=10)
    finally:
        if logger.poll() is None:
            logger.kill()
            logger.wait()
    logs = log_to_arrays.convert(log_path, tmp_path / "live.npz")
    received = [state.sequence for state in logs[channel].messages]
    assert received and set(received) <= set(range(published))
    assert np.load(tmp_path / "live.npz")[f"{channel}.command_total"].shape == (len(received), 3)


def _publish_until_logged(log_path: pathlib.Path, channel: str, timeout_s: float) -> int:
    """Publish states until lcm-logger has flushed some to ``log_path``; return how many were sent."""
    lcm_handle = lcm.LCM(LOCAL_URL)
    deadline, sequence = time.monotonic() + timeout_s, 0
    while time.monotonic() < deadline and not (log_path.exists() and log_path.stat().st_size > 0 and sequence > 20):
        lcm_handle.publish(channel, _state(sequence).encode())
        sequence += 1
        time.sleep(0.005)
    return sequence
