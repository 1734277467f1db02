"""The C++ Cheetah-Software bridge (bridge/): build, unit tests, same commands as the Python robot, and a
fake robot the adapter cannot tell from the simulator.

Skipped, with the reason, only when cmake, a C++ compiler or Debian's LCM (liblcm-dev, liblcm-bin)
is missing: ``.ci/run`` installs them. The build is kept per version of its inputs (tests/bridge_build.py); the
recorded runs are made by tests/bridge_runs.py.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import subprocess
import time

import lcm
import pytest

from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t
from common.link_profile import load_profile
from common.summary import parse_summary
from bridge_build import built_bridge, tool
from bridge_events import random_events, scripted_events
from bridge_player import play_in_python
from bridge_runs import (FAKE_ROBOT_SUMMARY, LOGGER_ATTEMPTS, SimulatorRun, missing_states, read_log,
                         record_simulator_run, run_fake_robot, tape_fields, tapes_by_sequence)
from lcm_process_support import REPO_ROOT, private_url, require_multicast


@pytest.fixture(scope="module")
def build_dir() -> pathlib.Path:
    """The bridge built with cmake (once per version of its sources and toolchain: tests/bridge_build.py)."""
    return built_bridge()


def test_the_cpp_unit_tests_pass(build_dir: pathlib.Path) -> None:
    result = subprocess.run([tool("ctest"), "--output-on-failure"], cwd=build_dir, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert "100% tests passed" in result.stdout


def test_the_kept_build_is_keyed_by_every_input(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A changed source or message file is a new key, so a kept build never stands in for other sources."""
    import shutil

    import bridge_build

    if bridge_build.missing_toolchain():
        pytest.skip(f"C++ bridge not built: {bridge_build.missing_toolchain()} is not installed")
    shutil.copytree(REPO_ROOT / "bridge", tmp_path / "bridge")
    shutil.copytree(REPO_ROOT / "lcm_types", tmp_path / "lcm_types", ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(bridge_build, "REPO_ROOT", tmp_path)
    keys = [bridge_build.build_key()]
    assert bridge_build.build_key() == keys[0]  # the same inputs, the same key
    for changed in ("bridge/src/command_mux.cpp", "lcm_types/robot_state_t.lcm"):
        with open(tmp_path / changed, "a") as source:
            source.write("\n")
        keys.append(bridge_build.build_key())
    assert len(set(keys)) == 3


# ---- the same commands as the Python robot loop ----------------------------------------------

def _play_in_cpp(build_dir: pathlib.Path, text: str) -> list[str]:
    result = subprocess.run([str(build_dir / "mux_replay"), "-"], input=text, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout.splitlines()


def _assert_same_lines(cpp: list[str], python: list[str]) -> None:
    """Event lines equal one for one (numbers as floats, exactly); count lines equal as sets."""
    cpp_events = [line for line in cpp if not line.startswith("count ")]
    python_events = [line for line in python if not line.startswith("count ")]
    assert len(cpp_events) == len(python_events)
    for index, (ours, theirs) in enumerate(zip(cpp_events, python_events)):
        if ours.startswith("tick "):
            ours_fields, theirs_fields = ours.split(), theirs.split()
            ours_numbers = [float(value) for value in ours_fields[2:8]]
            theirs_numbers = [float(value) for value in theirs_fields[2:8]]
            assert ours_numbers == theirs_numbers, f"event {index}: executed command differs\n{ours}\n{theirs}"
            assert ours_fields[:2] + ours_fields[8:] == theirs_fields[:2] + theirs_fields[8:], (
                f"event {index}: tape, status, flags or published state differ\n{ours[:200]}\n{theirs[:200]}")
        else:
            assert ours == theirs, f"event {index}: {ours!r} != {theirs!r}"
    assert sorted(line for line in cpp if line.startswith("count ")) == sorted(
        line for line in python if line.startswith("count "))


def test_scripted_tapes_give_the_same_commands_in_cpp_and_python(build_dir: pathlib.Path) -> None:
    """Late, expired, duplicate, stale, future, invalid and malformed tapes, fallbacks and an e-stop."""
    text = scripted_events().text()
    _assert_same_lines(_play_in_cpp(build_dir, text), play_in_python(text))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_tapes_give_the_same_commands_in_cpp_and_python(build_dir: pathlib.Path, seed: int) -> None:
    text = random_events(seed).text()
    _assert_same_lines(_play_in_cpp(build_dir, text), play_in_python(text))


def test_the_comparison_sees_one_ulp(build_dir: pathlib.Path) -> None:
    """The comparison can fail: one executed command moved by one ulp in the Python output is caught."""
    text = scripted_events().text()
    python = play_in_python(text)
    index = next(i for i, line in enumerate(python) if line.startswith("tick ") and float(line.split()[3]) != 0.0)
    fields = python[index].split()
    fields[3] = repr(math.nextafter(float(fields[3]), math.inf))
    python[index] = " ".join(fields)
    with pytest.raises(AssertionError, match="executed command differs"):
        _assert_same_lines(_play_in_cpp(build_dir, text), python)


# ---- one source for the limits -----------------------------------------------------------------

def test_the_generated_limits_header_is_the_yaml_of_today() -> None:
    """bridge/include/cheetah_bridge/safety_limits.hpp is what gen_bridge_limits makes of config/safety.yaml."""
    from tools.operate import gen_bridge_limits

    assert gen_bridge_limits.run(check=True) == 0, "run: python -m tools.operate.gen_bridge_limits"
    changed = dataclasses.replace(_safety_yaml(), max_roll_rad=0.45)
    assert "max_roll_rad = 0.45;" in gen_bridge_limits.header_text(changed)  # the check can fail


def _safety_yaml():
    from common.typed_config import load_yaml
    from robot_sim.safety import SafetyConfig

    return load_yaml(SafetyConfig, REPO_ROOT / "config" / "safety.yaml")


def test_the_compiled_bridge_limits_equal_config_safety_yaml(build_dir: pathlib.Path) -> None:
    """The bridge's SafetyConfig{} and the mux's max_delta_u, as compiled, are the YAML's numbers exactly."""
    import json

    from robot_sim.command_mux import CommandMuxConfig

    result = subprocess.run([str(build_dir / "bridge_limits")], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    compiled, yaml_limits = json.loads(result.stdout), dataclasses.asdict(_safety_yaml())
    mux_limit = compiled.pop("mux_max_delta_u")
    assert set(compiled) == set(yaml_limits) - {"estop_joint_damping_nms"}  # the bridge does not damp itself
    for key, value in compiled.items():
        assert value == (list(yaml_limits[key]) if isinstance(value, list) else yaml_limits[key]), key
    assert mux_limit == list(yaml_limits["max_delta_u"]) == list(CommandMuxConfig().max_delta_u)


def test_mux_replay_names_a_bad_line(build_dir: pathlib.Path) -> None:
    result = subprocess.run([str(build_dir / "mux_replay"), "-"], input="tick 0 0 0 0 1.0\n", capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 1 and "line 1: too few fields" in result.stderr


# ---- the fake robot against the adapter -----------------------------------------------------

@pytest.fixture(scope="module")
def simulator_run(build_dir: pathlib.Path, tmp_path_factory) -> SimulatorRun:
    """The simulator, in lockstep with the adapter (mpc, synced operator), recorded by lcm-logger."""
    return record_simulator_run(tmp_path_factory.mktemp("simulator_run"))


def test_the_adapter_cannot_tell_the_fake_robot_from_the_simulator(build_dir: pathlib.Path, simulator_run: SimulatorRun,
                                                                   tmp_path: pathlib.Path) -> None:
    """The C++ fake robot replays the simulator run's estimates through the bridge, in lockstep,
    against a fresh adapter. The adapter answers with the same tapes (all but their wall clock),
    and the bridge publishes byte for byte the states the simulator published."""
    run, ticks = simulator_run, simulator_run.ticks
    for _ in range(LOGGER_ATTEMPTS):  # as in the simulator run: retried only when the logger dropped
        fake_summary, fake_adapter = run_fake_robot(build_dir, run, tmp_path / "fake.lcmlog", "lockstep")
        assert fake_summary["answered"] == ticks // 10 and fake_summary["misses"] == 0, fake_summary
        fake_states, fake_tapes = read_log(tmp_path / "fake.lcmlog")
        if sorted(fake_states) == list(range(ticks)):
            break
    assert sorted(fake_states) == list(range(ticks)), \
        f"lcm-logger missed fake robot states in {LOGGER_ATTEMPTS} runs (last: {missing_states(fake_states, ticks)})"
    differing = [sequence for sequence in range(ticks) if fake_states[sequence] != run.states[sequence]]
    assert not differing, f"{len(differing)} states differ, first {differing[0]}"
    assert sorted(fake_tapes) == sorted(run.tapes) == list(range(0, ticks, 10))
    for sequence, tape in run.tapes.items():
        assert tape_fields(fake_tapes[sequence]) == tape_fields(tape), f"tape answering state {sequence} differs"
    largest = max(abs(value) for tape in run.tapes.values() for row in tape.delta_u for value in row)
    assert largest > 0.01, "the adapter only sent zero tapes: the comparison would prove little"
    assert fake_summary["max_abs_delta_u"] == run.robot_summary["max_abs_delta_u"]
    for key in ("ticks", "restarts", "out_of_order", "sequence_gaps", "bad_total", "non_finite_tapes"):
        assert fake_adapter[key] == run.adapter_summary[key], (key, fake_adapter[key], run.adapter_summary[key])


def test_the_fake_robot_in_real_time_plays_the_adapters_tapes_by_robot_time(
        build_dir: pathlib.Path, simulator_run: SimulatorRun, tmp_path: pathlib.Path) -> None:
    """Paced like hardware (no waiting for the adapter), the bridge takes tapes off the wire at each
    tick. Every published state that plays a tape plays the step robot time has reached, and its
    executed command is u + that step's delta_u exactly."""
    fake_summary, _ = run_fake_robot(build_dir, simulator_run, tmp_path / "realtime.lcmlog", "realtime")
    assert fake_summary["outcomes"].get("accepted", 0) > simulator_run.ticks // 20, fake_summary
    assert fake_summary["max_abs_delta_u"] > 0.01, fake_summary
    states, _ = read_log(tmp_path / "realtime.lcmlog")
    tapes = tapes_by_sequence(tmp_path / "realtime.lcmlog")
    playing = 0
    for data in states.values():
        state = robot_state_t.decode(data)
        assert state.clock_mode == robot_state_t.CLOCK_REAL_TIME and state.status == robot_state_t.STATUS_OK
        if state.tape_sequence == robot_state_t.NO_TAPE:
            assert list(state.command_total) == [u + 0.0 for u in state.command_operator]
            continue
        playing += 1
        tape = tapes[state.tape_sequence]
        assert state.tape_step == (state.utime - tape.answers_utime) // round(tape.step_s * 1e6)
        expected = [u + du for u, du in zip(state.command_operator, tape.delta_u[state.tape_step])]
        assert list(state.command_total) == expected, state.sequence
    assert playing > simulator_run.ticks // 2, f"a tape played in only {playing} of {len(states)} states"


def test_the_fake_robot_refuses_a_url_that_leaves_the_host(build_dir: pathlib.Path, tmp_path: pathlib.Path) -> None:
    replay = tmp_path / "replay.txt"
    replay.write_text("tick 0 0 0 0" + " 0.0" * 34 + "\n")
    leaves_the_host = load_profile(REPO_ROOT / "config" / "real_robot.yaml").lcm_url  # the robot network's URL
    assert "ttl=0" not in leaves_the_host
    result = subprocess.run([str(build_dir / "fake_robot"), "--lcm-url", leaves_the_host,
                             "--replay", str(replay)], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "ttl=0" in result.stderr


def test_the_fake_robot_on_an_lcm_operator_stops_when_the_operator_goes_silent(build_dir: pathlib.Path,
                                                                                tmp_path: pathlib.Path) -> None:
    """The watchdog's dry run in C++: a real-time fake robot taking u from operator_command (--operator lcm).
    A light operator sends 1 m/s for 1 s and stops; the bridge publishes STATUS_OPERATOR_TIMEOUT and ramps
    the executed command to zero within 1 s of the silence (0.5 s timeout, 0.5 s ramp at 2 m/s^2)."""
    import threading

    from lcm_process_support import StateWatcher
    from lcm_types.cheetah_lcm import velocity_command_t

    url = private_url()
    require_multicast(url)
    replay = tmp_path / "standing.txt"  # 3 s of a robot standing still: the estimate does not matter here
    replay.write_text("".join(f"tick {tick * 2000} 0 0 0" + " 0.0" * 21 + " 1.0 0.0 0.0 0.0" + " 0.0" * 8 + "\n"
                              for tick in range(1500)))
    watcher, handle, stop = StateWatcher(url), lcm.LCM(url), threading.Event()

    def operator() -> None:
        command = velocity_command_t()
        command.command = [0.0, 1.0, 0.0]
        while not stop.wait(0.02):
            handle.publish(channels.OPERATOR_COMMAND, command.encode())

    sender = threading.Thread(target=operator, daemon=True)
    try:
        fake = subprocess.Popen([str(build_dir / "fake_robot"), "--lcm-url", url, "--replay", str(replay), "--mode",
                                 "realtime", "--operator", "lcm"], stdout=subprocess.PIPE, text=True)
        sender.start()
        deadline = time.monotonic() + 30.0
        while (not watcher.states or watcher.latest_time_s < 1.0) and time.monotonic() < deadline:
            time.sleep(0.01)
        stop.set()
        silent_from_s = watcher.latest_time_s
        output, _ = fake.communicate(timeout=60)
    finally:
        stop.set()
        watcher.close()
    summary = parse_summary(output, FAKE_ROBOT_SUMMARY)
    assert fake.returncode == 0 and summary["operator_timeouts"] == 1, output
    walking = [s for s in watcher.states if 0.5 <= s.utime * 1e-6 <= silent_from_s - 0.05]
    assert walking and all(s.command_total[1] == 1.0 and s.status == robot_state_t.STATUS_OK for s in walking)
    stopped = [s for s in watcher.states if s.utime * 1e-6 >= silent_from_s + 1.05]
    assert stopped and all(s.command_total == (0.0, 0.0, 0.0) for s in stopped)
    assert all(s.status == robot_state_t.STATUS_OPERATOR_TIMEOUT for s in stopped)
