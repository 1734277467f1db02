"""Offline replay: a log recorded by lcm-logger from a live lockstep run, replayed with ``--offline``, gives the
live run's tapes; a ``file://`` URL is refused at start-up with a pointer to ``--offline`` and lcm-logplayer."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import time

import lcm
import numpy as np

from lcm_process_support import REPO_ROOT, SHORT_TIMELINE, TEST_ENVIRONMENT, private_url, process_group, require_multicast
from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t
from robot_sim.robot_loop_stats import parse_summary
from common.lcm_url import SELF_TEST_CHANNEL_PREFIX
from tools.operate.process_group import python_module

LCM_LOGGER = pathlib.Path(sys.executable).parent / "lcm-logger"
POLICY = "mpc+finetune"  # DMDc-MPC tapes with both filters learning: every tape depends on all earlier states
DURATION_S = 2.0
WALL_TIMEOUT_S = 120.0
TOLERANCE = 1e-12
LOGGER_ATTEMPTS = 3  # lcm-logger is a UDP observer: on a loaded host it may drop a message, then the run is redone


def _tapes(log_path: pathlib.Path) -> dict[int, command_tape_t]:
    """answers_sequence -> tape of the log (a repeat of a tape for a resent state counted once)."""
    event_log = lcm.EventLog(str(log_path), "r")
    tapes = {}
    for event in event_log:
        if event.channel == channels.ADAPTER_TAPE:
            tape = command_tape_t.decode(event.data)
            tapes.setdefault(tape.answers_sequence, tape)
    event_log.close()
    return tapes


def _state_sequences(log_path: pathlib.Path) -> set[int]:
    """Sequence numbers of the robot states in the log."""
    event_log = lcm.EventLog(str(log_path), "r")
    sequences = {robot_state_t.decode(event.data).sequence for event in event_log
                 if event.channel == channels.ADAPTER_STATE}
    event_log.close()
    return sequences


def _channels(log_path: pathlib.Path) -> set[str]:
    event_log = lcm.EventLog(str(log_path), "r")
    names = {event.channel for event in event_log}
    event_log.close()
    return names


def _record_lockstep_run(url: str, log_path: pathlib.Path) -> dict:
    """lcm-logger on ``url`` around a lockstep launch of robot, adapter and timeline; the robot's summary."""
    with process_group() as group:
        logger = group.start("logger", [str(LCM_LOGGER), "-f", "-l", url, str(log_path)])
        deadline = time.monotonic() + 10.0
        while not log_path.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        launch = group.start("launch", python_module(
            "tools.operate.launch", "--lcm-url", url, "--timeline", SHORT_TIMELINE, "--mode", "lockstep", "--duration",
            str(DURATION_S), "--policy", POLICY, "--timeout", str(WALL_TIMEOUT_S)))
        assert launch.wait(WALL_TIMEOUT_S + 10.0) == 0, launch.output[-3000:]
        time.sleep(0.3)  # the logger flushes every 100 ms
        logger.stop()
    summary = parse_summary(launch.output)
    assert summary is not None, launch.output[-3000:]
    return summary


def _record_complete_lockstep_run(url: str, log_path: pathlib.Path) -> None:
    """A recorded lockstep run whose log holds every state the robot published and every tape it accepted.

    A log that misses one (the logger dropped it; the robot's own counts say what was sent) is recorded
    again, at most LOGGER_ATTEMPTS times: the replay of a log with a hole is not the live run.
    """
    for _ in range(LOGGER_ATTEMPTS):
        summary = _record_lockstep_run(url, log_path)
        states, tapes = _state_sequences(log_path), _tapes(log_path)
        if states == set(range(summary["ticks"])) and len(tapes) == summary["tapes_accepted"]:
            return
        print(f"lcm-logger dropped: {len(states)} of {summary['ticks']} states, {len(tapes)} of "
              f"{summary['tapes_accepted']} tapes logged; recording again", file=sys.stderr)
        log_path.unlink()
    raise AssertionError(f"lcm-logger missed messages in {LOGGER_ATTEMPTS} runs: {len(states)} of "
                         f"{summary['ticks']} states and {len(tapes)} of {summary['tapes_accepted']} tapes logged")


def test_offline_tapes_equal_the_live_lockstep_run(tmp_path: pathlib.Path) -> None:
    url = private_url()
    require_multicast(url)
    log_path, out_path, plot_path = tmp_path / "run.lcm", tmp_path / "replay.lcm", tmp_path / "replay.png"
    _record_complete_lockstep_run(url, log_path)
    result = subprocess.run(python_module("adapter.adapter_process", "--offline", str(log_path), "--policy", POLICY,
                                          "--out", str(out_path), "--plot", str(plot_path)),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    live, replayed = _tapes(log_path), _tapes(out_path)
    expected_ticks = round(DURATION_S / 0.02)
    assert len(live) >= expected_ticks - 1, sorted(live)
    assert set(replayed) == set(live)
    adapting = [s for s, tape in live.items() if tape.policy == command_tape_t.POLICY_DMDC_MPC]
    assert len(adapting) > expected_ticks // 4  # real DMDc-MPC tapes (after warm-up), not zeros alone
    for sequence, tape in live.items():
        other = replayed[sequence]
        assert (other.answers_utime, other.num_steps, other.policy) == (tape.answers_utime, tape.num_steps,
                                                                        tape.policy)
        np.testing.assert_allclose(other.delta_u, tape.delta_u, rtol=0.0, atol=TOLERANCE)
    assert max(np.abs(live[s].delta_u).max() for s in adapting) > 1e-3
    assert plot_path.stat().st_size > 10_000
    assert not any(name.startswith(SELF_TEST_CHANNEL_PREFIX) for name in _channels(log_path))  # self-test elsewhere


def test_offline_writes_npz(tmp_path: pathlib.Path) -> None:
    log_path = tmp_path / "states.lcm"
    _write_fake_lockstep_log(log_path, states=101)
    out_path = tmp_path / "replay.npz"
    result = subprocess.run(python_module("adapter.adapter_process", "--offline", str(log_path), "--out",
                                          str(out_path)), cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True,
                            text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-3000:]
    with np.load(out_path) as arrays:
        assert list(arrays["answers_sequence"]) == list(range(0, 101, 10))
        assert arrays["delta_u"].shape == (11, 10, 3) and not arrays["delta_u"].any()  # passthrough: zero tapes
        assert arrays["velocity_measured"].shape == (11, 3)
    assert (tmp_path / "replay.npz.png").is_file()


def _write_fake_lockstep_log(path: pathlib.Path, states: int) -> None:
    """A log of lockstep states every 2 ms, each followed by the operator command stamped with its time."""
    from lcm_types.cheetah_lcm import robot_state_t, velocity_command_t

    event_log = lcm.EventLog(str(path), "w", overwrite=True)
    for sequence in range(states):
        state, command = robot_state_t(), velocity_command_t()
        state.sequence, state.utime, state.clock_mode = sequence, sequence * 2000, robot_state_t.CLOCK_LOCKSTEP
        command.utime, command.sequence, command.command = state.utime, sequence, [0.0, 0.5, 0.0]
        event_log.write_event(state.utime, channels.ADAPTER_STATE, state.encode())
        event_log.write_event(state.utime + 100, channels.OPERATOR_COMMAND, command.encode())
    event_log.close()


def test_file_url_is_refused_with_a_pointer(tmp_path: pathlib.Path) -> None:
    log_path = tmp_path / "states.lcm"
    _write_fake_lockstep_log(log_path, states=3)
    result = subprocess.run(python_module("adapter.adapter_process", "--lcm-url", f"file://{log_path}?mode=r"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    lines = result.stdout.strip().splitlines()
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(lines) == 1 and "--offline" in lines[0] and "lcm-logplayer" in lines[0], lines
    assert "Traceback" not in result.stderr
