"""Offline replay: a log recorded by lcm-logger from a live lockstep run, replayed with ``--offline``, gives the
live run's tapes, with or without its operator_command channel (a log like ``make demo``'s holds only
adapter_state and ground_truth); a replay that answers too few states warns; a ``file://`` URL is refused
at start-up with a pointer to ``--offline`` and lcm-logplayer."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import time

import lcm
import numpy as np
import pytest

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
            str(DURATION_S), "--policy", POLICY, "--timeout", str(WALL_TIMEOUT_S), "--ground-truth"))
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


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> pathlib.Path:
    """The log of a live lockstep run (robot with ground truth, adapter, timeline) holding every state and tape."""
    url = private_url()
    require_multicast(url)
    log_path = tmp_path_factory.mktemp("recorded") / "run.lcm"
    _record_complete_lockstep_run(url, log_path)
    return log_path


def _offline(log_path: pathlib.Path, policy: str, out_path: pathlib.Path, *extra: str) -> subprocess.CompletedProcess:
    result = subprocess.run(python_module("adapter.adapter_process", "--offline", str(log_path), "--policy", policy,
                                          "--out", str(out_path), *extra),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def test_offline_tapes_equal_the_live_lockstep_run(recorded_run: pathlib.Path, tmp_path: pathlib.Path) -> None:
    log_path, out_path, plot_path = recorded_run, tmp_path / "replay.lcm", tmp_path / "replay.png"
    result = _offline(log_path, POLICY, out_path, "--plot", str(plot_path))
    assert "u from each state's command_operator, the switches from operator_command" in result.stdout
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


def _copy_channels(source: pathlib.Path, target: pathlib.Path, keep: set[str]) -> None:
    """The events of ``source`` on the ``keep`` channels, in order, as a new log."""
    reader, writer = lcm.EventLog(str(source), "r"), lcm.EventLog(str(target), "w", overwrite=True)
    for event in reader:
        if event.channel in keep:
            writer.write_event(event.timestamp, event.channel, event.data)
    reader.close()
    writer.close()


def test_a_demo_like_log_without_operator_commands_replays_one_tick_per_lockstep_point(
        recorded_run: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """The issue's case: the demo logs adapter_state and ground_truth only. The replay says it takes u from the
    states and the switches as off, answers every lockstep point once, and (the switches being unused by the
    policy) gives the live run's tapes."""
    demo_like = tmp_path / "demo_like.lcmlog"
    _copy_channels(recorded_run, demo_like, {channels.GROUND_TRUTH, channels.ADAPTER_STATE})  # tools.paper.demo's
    assert _channels(demo_like) == {channels.GROUND_TRUTH, channels.ADAPTER_STATE}
    result = _offline(demo_like, "mpc", tmp_path / "mpc.npz")
    said = [line for line in result.stdout.splitlines() if "has no operator_command channel" in line]
    assert len(said) == 1 and "command_operator" in said[0] and "switches" in said[0], result.stdout
    assert "warning" not in result.stdout
    lockstep_points = sorted(s for s in _state_sequences(demo_like) if s % 10 == 0)
    with np.load(tmp_path / "mpc.npz") as arrays:
        assert list(arrays["answers_sequence"]) == lockstep_points  # one tick per lockstep point
        assert (arrays["tape_policy"] == command_tape_t.POLICY_DMDC_MPC).sum() > len(lockstep_points) // 4
        assert np.abs(arrays["velocity_steady_state"]).max() > 0.1  # the MLP's estimate, not zeros
    _offline(demo_like, POLICY, tmp_path / "same.lcm")
    live, replayed = _tapes(recorded_run), _tapes(tmp_path / "same.lcm")
    assert set(replayed) == set(live)
    for sequence, tape in live.items():
        np.testing.assert_allclose(replayed[sequence].delta_u, tape.delta_u, rtol=0.0, atol=TOLERANCE)


def test_a_replay_that_answers_too_few_states_warns(tmp_path: pathlib.Path) -> None:
    """A lockstep log whose one operator command never reaches the states' time: the replay waits through the
    log for it (as a synced adapter would) and answers one state of eleven, and says so."""
    from lcm_types.cheetah_lcm import velocity_command_t

    log_path = tmp_path / "stuck.lcm"
    _write_fake_lockstep_log(log_path, states=101)
    stuck = tmp_path / "stuck_operator.lcm"
    reader, writer = lcm.EventLog(str(log_path), "r"), lcm.EventLog(str(stuck), "w", overwrite=True)
    writer.write_event(0, channels.OPERATOR_COMMAND, velocity_command_t().encode())  # stamped 0, never again
    for event in reader:
        if event.channel == channels.ADAPTER_STATE:
            writer.write_event(event.timestamp, event.channel, event.data)
    reader.close()
    writer.close()
    result = _offline(stuck, "passthrough", tmp_path / "stuck.npz")
    warnings = [line for line in result.stdout.splitlines() if "warning: the replay answered" in line]
    assert len(warnings) == 1 and "11 adapter periods" in warnings[0], result.stdout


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
