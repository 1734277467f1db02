"""Both LCM edges in one process over memq://: encode/decode round trips and bad-input counting."""

from __future__ import annotations

import types

import lcm
import numpy as np
import pytest

from adapter.lcm_bridge import AdapterLink, RobotStateSample, encode_tape
from lcm_types import channels, receiving
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t, velocity_command_t
from robot_sim.command_mux import CommandMux
from robot_sim.lcm_bridge import ClockMode, RobotLink, encode_state, mark_resent, state_flags
from robot_sim.simulation import RobotStatus


def fake_state(time_s: float = 0.04) -> types.SimpleNamespace:
    """Just the attributes ``state_message`` and ``encode_state`` read, with recognisable values."""
    estimate = types.SimpleNamespace(
        position=np.array([1.0, 2.0, 0.3]), velocity_world=np.array([0.5, 0.0, 0.0]),
        velocity_body=np.array([0.49, 0.01, 0.0]), rpy=np.array([0.0, 0.01, 0.2]),
        omega_body=np.array([0.0, 0.0, 0.3]), omega_world=np.array([0.0, 0.0, 0.31]),
        quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]))
    return types.SimpleNamespace(time_s=time_s, estimate=estimate, contact_phase=np.array([0.1, 0.6, 0.6, 0.1]),
                                 stance_progress=np.zeros(4), command_operator=np.array([0.3, 0.5, 0.0]),
                                 command_total=np.array([0.3, 0.6, 0.0]), status=RobotStatus.OK)


@pytest.fixture
def memq() -> lcm.LCM:
    return lcm.LCM("memq://")


def test_state_reaches_the_adapter_as_plain_values(memq: lcm.LCM) -> None:
    states: list[RobotStateSample] = []
    robot = RobotLink("memq://", on_operator=lambda _: None, on_tape=lambda _: None, lcm_handle=memq)
    adapter = AdapterLink("memq://", on_state=states.append, on_operator=lambda _: None, lcm_handle=memq)
    playback = CommandMux().command(np.zeros(3), 0)
    message = encode_state(fake_state(), 40_000, 20, playback, ClockMode.LOCKSTEP, state_flags(playback))
    robot.publish_state(message)
    robot.publish_state(mark_resent(message))
    adapter.handle(0.5)
    first, resent = states
    assert (first.sequence, first.utime, first.lockstep, first.status_ok) == (20, 40_000, True, True)
    assert not first.resent and resent.resent and resent.sequence == 20
    np.testing.assert_allclose(first.velocity, [0.31, 0.49, 0.01])
    np.testing.assert_allclose(first.command_total, [0.3, 0.6, 0.0])


def test_tape_reaches_the_robot(memq: lcm.LCM) -> None:
    tapes = []
    robot = RobotLink("memq://", on_operator=lambda _: None, on_tape=tapes.append, lcm_handle=memq)
    adapter = AdapterLink("memq://", on_state=lambda _: None, on_operator=lambda _: None, lcm_handle=memq)
    answered = types.SimpleNamespace(sequence=20, utime=40_000)
    adapter.publish_tape(encode_tape(123, 4, answered, 0.02, np.full((10, 3), 0.05), 1))
    robot.handle(0.5)
    (tape,) = tapes
    assert (tape.sequence, tape.answers_sequence, tape.answers_utime, tape.policy) == (4, 20, 40_000, 1)
    assert tape.delta_u.shape == (10, 3) and tape.step_s == 0.02


def _bad_packets(expected_type: type, other: object) -> list[tuple[bytes, str]]:
    """Random bytes, a truncated message and a message of another type, with their reason kinds."""
    good = expected_type().encode()
    rng = np.random.default_rng(0)
    return [(rng.bytes(37), receiving.UNKNOWN_TYPE), (b"\x01\x02", receiving.TOO_SHORT),
            (good[: len(good) // 2], receiving.TRUNCATED), (other.encode(), receiving.WRONG_TYPE),
            (good + b"\x00", receiving.TRAILING_BYTES)]


def test_robot_counts_bad_input_per_channel_and_kind(memq: lcm.LCM) -> None:
    received = []
    robot = RobotLink("memq://", on_operator=received.append, on_tape=received.append, lcm_handle=memq)
    for channel, expected in [(channels.OPERATOR_COMMAND, velocity_command_t), (channels.ADAPTER_TAPE, command_tape_t)]:
        for data, _ in _bad_packets(expected, adapter_status_t()):
            memq.publish(channel, data)
    robot.handle(0.5)
    assert not received
    counts = robot.bad_input.by_channel()
    expected_kinds = {kind: 1 for _, kind in _bad_packets(velocity_command_t, adapter_status_t())}
    assert counts[channels.OPERATOR_COMMAND] == expected_kinds
    assert counts[channels.ADAPTER_TAPE] == expected_kinds


def test_adapter_counts_bad_input_and_ignores_ground_truth(memq: lcm.LCM) -> None:
    received = []
    adapter = AdapterLink("memq://", on_state=received.append, on_operator=received.append, lcm_handle=memq)
    listened = [(channels.ADAPTER_STATE, robot_state_t), (channels.OPERATOR_COMMAND, velocity_command_t)]
    for channel, expected in listened:
        for data, _ in _bad_packets(expected, adapter_status_t()):
            memq.publish(channel, data)
    memq.publish(channels.GROUND_TRUTH, b"not even looked at")
    adapter.handle(0.5)
    assert not received
    assert adapter.bad_input.total == 10 and channels.GROUND_TRUTH not in adapter.bad_input.by_channel()


def test_non_finite_state_is_counted(memq: lcm.LCM) -> None:
    adapter = AdapterLink("memq://", on_state=lambda _: pytest.fail("bad state used"), on_operator=lambda _: None,
                          lcm_handle=memq)
    message = robot_state_t()
    message.vBody = [float("nan"), 0.0, 0.0]
    memq.publish(channels.ADAPTER_STATE, message.encode())
    adapter.handle(0.5)
    assert adapter.bad_input.by_channel() == {channels.ADAPTER_STATE: {receiving.NON_FINITE: 1}}


def test_non_finite_tape_is_counted_and_never_reaches_the_mux(memq: lcm.LCM) -> None:
    robot = RobotLink("memq://", on_operator=lambda _: None, on_tape=lambda _: pytest.fail("bad tape used"),
                      lcm_handle=memq)
    message = command_tape_t()
    message.step_s, message.num_steps, message.delta_u = 0.02, 1, [[0.0, float("nan"), 0.0]]
    memq.publish(channels.ADAPTER_TAPE, message.encode())
    robot.handle(0.5)
    assert robot.bad_input.by_channel() == {channels.ADAPTER_TAPE: {receiving.NON_FINITE: 1}}


def test_bad_input_log_is_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    now = [0.0]
    log = receiving.BadInputLog(log_interval_s=5.0, clock=lambda: now[0])
    with caplog.at_level("WARNING", logger="cheetah_adapt.lcm"):
        for _ in range(100):
            log.record("x", "too_short", "2 bytes")
        now[0] = 6.0
        log.record("x", "too_short", "2 bytes")
    assert log.counts[("x", "too_short")] == 101
    assert len(caplog.records) == 2 and "99 more" in caplog.records[1].getMessage()
