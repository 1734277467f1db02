"""Recorded runs of tests/test_bridge.py: the simulator and the C++ fake robot against a fresh adapter, logged.

Each run is lcm-logger, an ``mpc`` adapter with a synced operator timeline, and a robot (the
simulator in lockstep, or ``bridge/tools/fake_robot`` replaying the simulator's run). A run whose log
misses a state (the logger is a UDP observer and may drop one on a loaded host) is recorded again.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

import lcm

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from common.link_profile import with_receive_buffer
from common.summary import parse_summary
from lcm_process_support import adapter_argv, private_url, process_group, require_multicast, robot_argv, timeline_argv
from lcm_types import channels, wire
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.operate import bridge_replay
from tools.operate.process_group import wait_for_line

REPLAY_DURATION_S = 2.0
PROCESS_TIMEOUT_S = 240.0  # generous for a loaded 2-core machine
FAKE_ROBOT_SUMMARY = "fake robot summary json: "
LOGGER_RECEIVE_BUFFER_BYTES = 4_194_304

TIMELINE = """\
- {t: 0.0, command: [0.0, 0.5, 0.0], flags: [adaptation_enable]}
- {t: 1.0, command: [0.2, 0.6, 0.0], flags: [adaptation_enable]}
"""


LOGGER_ATTEMPTS = 3


def _logger_argv(url: str, path: pathlib.Path) -> list[str]:
    logger = "/usr/bin/lcm-logger" if pathlib.Path("/usr/bin/lcm-logger").exists() else "lcm-logger"
    # the fake robot sends each lockstep period's 10 states back to back: give the logger room
    return [logger, f"--lcm-url={with_receive_buffer(url, LOGGER_RECEIVE_BUFFER_BYTES)}", "--quiet", "--force",
            str(path)]


def read_log(path: pathlib.Path) -> tuple[dict[int, bytes], dict[int, command_tape_t]]:
    """States by sequence (RESENT flag cleared) and the first tape answering each state."""
    states: dict[int, bytes] = {}
    tapes: dict[int, command_tape_t] = {}
    for event in lcm.EventLog(str(path), "r"):
        if event.channel == channels.ADAPTER_STATE:
            message, reason = wire.decode_or_none(robot_state_t, event.data)
            assert message is not None, reason
            message.flags &= ~robot_state_t.FLAG_RESENT
            states.setdefault(message.sequence, message.encode())
        elif event.channel == channels.ADAPTER_TAPE:
            tape, reason = wire.decode_or_none(command_tape_t, event.data)
            assert tape is not None, reason
            tapes.setdefault(tape.answers_sequence, tape)
    return states, tapes


def _run_against_adapter(url: str, robot: list[str], log: pathlib.Path, timeline: pathlib.Path):
    """Logger, adapter (mpc), operator timeline and a robot; the robot's and the adapter's output."""
    with process_group() as group:
        logger = group.start("logger", _logger_argv(url, log))
        adapter = group.start("adapter", adapter_argv(url, "--sync-operator") + ["--policy", "mpc"])
        assert wait_for_line(adapter, "waiting for robot states", 120.0), adapter.output[-2000:]
        group.start("operator", timeline_argv(url, str(timeline)))
        robot_child = group.start("robot", robot)
        code = robot_child.wait(PROCESS_TIMEOUT_S)
        for name in ("operator", "adapter"):  # the publishers first: with them running the log never stops growing
            group.children[name].stop()
        _wait_until_written(log)
        group.stop_all()
    assert logger.returncode is not None
    return code, robot_child.output, adapter.output


def _wait_until_written(log: pathlib.Path, settle_s: float = 0.5, timeout_s: float = 20.0) -> None:
    """Wait until lcm-logger has written what it received (the file stops growing)."""
    deadline, size = time.monotonic() + timeout_s, -1
    while time.monotonic() < deadline:
        time.sleep(settle_s)
        current = log.stat().st_size if log.exists() else -1
        if current == size and current > 0:
            return
        size = current


def missing_states(states: dict[int, bytes], ticks: int) -> str:
    """Which of the ``ticks`` state sequences a log lacks: count, first and last (where a drop happened)."""
    missing = sorted(set(range(ticks)) - set(states))
    return f"{len(missing)} of {ticks} missing, first {missing[0]}, last {missing[-1]}" if missing else "none missing"


def _replay_line(state: bytes) -> str:
    """The fake robot's input for one recorded state: clock, estimate, phases, operator command."""
    message = robot_state_t.decode(state)
    assert message.status == robot_state_t.STATUS_OK, f"state {message.sequence}: status {message.status}"
    numbers = [*message.command_operator, *message.p, *message.vWorld, *message.vBody, *message.rpy,
               *message.omegaBody, *message.omegaWorld, *message.quat, *message.contact_phase,
               *message.stance_progress]
    return " ".join(["tick", str(message.utime), "0", "0", "0", *(repr(float(value)) for value in numbers)])


def tape_fields(tape: command_tape_t) -> tuple:
    """Everything in a tape but its utime (the adapter's wall clock)."""
    return (tape.sequence, tape.answers_sequence, tape.answers_utime, tape.step_s, tape.policy, tape.num_steps,
            [list(row) for row in tape.delta_u])


@dataclasses.dataclass(frozen=True)
class SimulatorRun:
    """A recorded lockstep simulator run against the mpc adapter, and the replay file made from it."""

    ticks: int
    states: dict[int, bytes]
    tapes: dict[int, command_tape_t]
    robot_summary: dict
    adapter_summary: dict
    replay: pathlib.Path
    timeline: pathlib.Path


def record_simulator_run(directory: pathlib.Path) -> SimulatorRun:
    """The simulator, in lockstep with the adapter (mpc, synced operator), recorded by lcm-logger into ``directory``."""
    url = private_url()
    require_multicast(url)
    timeline = directory / "timeline.yaml"
    timeline.write_text(TIMELINE)
    simulator = robot_argv(url, "lockstep", REPLAY_DURATION_S, "--seed", "3", "--sync-operator")
    ticks = round(REPLAY_DURATION_S / 0.002)
    for _ in range(LOGGER_ATTEMPTS):  # the logger is a UDP observer: on a loaded host it may drop
        code, robot_output, adapter_output = _run_against_adapter(url, simulator, directory / "sim.lcmlog", timeline)
        summary, adapter_summary = parse_robot_summary(robot_output), parse_adapter_summary(adapter_output)
        assert code == 0 and summary is not None and summary["misses"] == 0, robot_output[-3000:]
        assert adapter_summary is not None, adapter_output[-3000:]
        states, tapes = read_log(directory / "sim.lcmlog")
        if sorted(states) == list(range(ticks)):
            break
    assert sorted(states) == list(range(ticks)), f"lcm-logger missed simulator states in {LOGGER_ATTEMPTS} runs " \
                                             f"(the last: {missing_states(states, ticks)})"
    assert all(robot_state_t.decode(states[sequence]).status == robot_state_t.STATUS_OK for sequence in range(ticks))
    replay = directory / "replay.txt"  # with the tool docs/real_robot.md's dry run uses
    assert bridge_replay.run(log_path=directory / "sim.lcmlog", out=replay) == 0
    assert replay.read_text() == "".join(_replay_line(states[sequence]) + "\n" for sequence in range(ticks))
    return SimulatorRun(ticks, states, tapes, summary, adapter_summary, replay, timeline)


def run_fake_robot(build_dir: pathlib.Path, run: SimulatorRun, log: pathlib.Path, mode: str):
    """The fake robot replaying ``run`` against a fresh adapter: its summary and the adapter's."""
    url = private_url()
    fake = [str(build_dir / "fake_robot"), "--lcm-url", url, "--replay", str(run.replay), "--mode", mode]
    code, fake_output, adapter_output = _run_against_adapter(url, fake, log, run.timeline)
    assert code == 0, fake_output[-3000:]
    fake_summary, adapter_summary = parse_summary(fake_output, FAKE_ROBOT_SUMMARY), parse_adapter_summary(adapter_output)
    assert fake_summary is not None and adapter_summary is not None, fake_output[-3000:] + adapter_output[-3000:]
    assert fake_summary["ticks"] == run.ticks and fake_summary["bad_input"] == {}, fake_summary
    assert adapter_summary["bad_total"] == 0 and adapter_summary["ticks"] == run.ticks // 10, adapter_summary
    return fake_summary, adapter_summary


def tapes_by_sequence(path: pathlib.Path) -> dict[int, command_tape_t]:
    tapes = {}
    for event in lcm.EventLog(str(path), "r"):
        if event.channel == channels.ADAPTER_TAPE:
            tape = command_tape_t.decode(event.data)
            tapes.setdefault(tape.sequence, tape)
    return tapes
