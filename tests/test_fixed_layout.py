"""The one-struct codec (``lcm_types.fixed_layout``) against the generated lcm-gen classes, its oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adapter.lcm_bridge import STATE_LAYOUT, decode_state, state_from_values
from lcm_types import receiving
from lcm_types.cheetah_lcm import command_tape_t, ground_truth_t, robot_state_t, velocity_command_t
from lcm_types.fixed_layout import FixedLayout, VariableLengthError
from robot_sim.command_mux import CommandMux
from robot_sim.lcm_bridge import ClockMode, encode_state, mark_resent, state_flags, state_message
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tests.test_lcm_bridges import fake_state

FIXED_TYPES = (robot_state_t, velocity_command_t, ground_truth_t)


def random_message(message_type: type, rng: np.random.Generator):
    """A message of ``message_type`` with every field random (floats over many magnitudes)."""
    message = message_type()
    layout = FixedLayout(message_type)
    for name, type_name in zip(message_type.__slots__, message_type.__typenames__):
        field = layout.fields[name]
        width = 1 if isinstance(field, int) else field.stop - field.start
        if type_name == "double":
            values = (rng.standard_normal(width) * 10.0 ** rng.integers(-300, 300, width)).tolist()
        elif type_name == "boolean":
            values = rng.integers(0, 2, width).astype(bool).tolist()
        else:
            bits = {"int64_t": 63, "int32_t": 31, "int8_t": 7}[type_name]
            values = rng.integers(-(2 ** bits), 2 ** bits - 1, width, endpoint=True).tolist()
        setattr(message, name, values[0] if isinstance(field, int) else layout.nested(name, values))
    return message


@pytest.mark.parametrize("message_type", FIXED_TYPES, ids=lambda t: t.__name__)
def test_pack_and_unpack_equal_the_generated_codec(message_type):
    rng = np.random.default_rng(7)
    layout = FixedLayout(message_type)
    for _ in range(200):
        message = random_message(message_type, rng)
        data = message.encode()
        assert layout.size == len(data)
        assert layout.pack(layout.values_of(message)) == data
        values = layout.unpack(data)
        decoded = message_type.decode(data)
        assert list(values) == layout.values_of(decoded)


def test_variable_length_types_have_no_fixed_layout():
    with pytest.raises(VariableLengthError, match="delta_u"):
        FixedLayout(command_tape_t)


def test_encode_state_equals_the_generated_message_for_simulated_ticks():
    sim = build_simulation(load_scenario(), seed=3)
    sim.reset()
    mux = CommandMux()
    for tick in range(60):
        playback = mux.command(np.array([0.2, 0.8, 0.1]), tick * 2000)
        state = sim.step(np.array([0.2, 0.8, 0.1]), playback.delta_u)
        flags = state_flags(playback, overrun=tick % 7 == 0)
        for mode in ClockMode:
            fast = encode_state(state, tick * 2000, tick, playback, mode, flags)
            assert fast.data == state_message(state, tick * 2000, tick, playback, mode, flags).encode()
    resent_reference = state_message(state, 0, 5, playback, ClockMode.LOCKSTEP, flags)
    resent_reference.flags |= robot_state_t.FLAG_RESENT
    resent = mark_resent(encode_state(state, 0, 5, playback, ClockMode.LOCKSTEP, flags))
    assert resent.data == resent_reference.encode() and (resent.sequence, resent.utime) == (5, 0)


def test_state_from_values_equals_decode_state():
    rng = np.random.default_rng(11)
    playback = CommandMux().command(np.zeros(3), 0)
    datas = [encode_state(fake_state(), 40_000, 20, playback, ClockMode.LOCKSTEP, state_flags(playback)).data]
    datas += [random_message(robot_state_t, rng).encode() for _ in range(100)]
    for data in datas:
        fast = state_from_values(STATE_LAYOUT.unpack(data))
        reference = decode_state(robot_state_t.decode(data))
        for name, value in vars(reference).items():
            np.testing.assert_array_equal(getattr(fast, name), value, err_msg=name)


def _bad_states() -> list[bytes]:
    good = robot_state_t().encode()
    packets = [b"\x01\x02", good[:100], good + b"\x00", velocity_command_t().encode(),
               np.random.default_rng(0).bytes(len(good))]
    layout = FixedLayout(robot_state_t)
    for name, type_name in zip(robot_state_t.__slots__, robot_state_t.__typenames__):
        if type_name == "double":
            for bad in (math.nan, math.inf, -math.inf):
                values = layout.values_of(robot_state_t())
                values[layout.fields[name].start] = bad
                packets.append(layout.pack(values))
    return packets


def test_bad_packets_get_the_generated_decoders_reasons():
    fast_log, reference_log = receiving.BadInputLog(), receiving.BadInputLog()
    for data in _bad_states():
        assert fast_log.decode_values("state", STATE_LAYOUT, data) is None
        assert reference_log.decode("state", robot_state_t, data) is None
    assert fast_log.counts == reference_log.counts and fast_log.last_reason == reference_log.last_reason
    double_fields = robot_state_t.__typenames__.count("double")
    assert fast_log.counts[("state", receiving.NON_FINITE)] == 3 * double_fields == 33


def test_an_overflowing_sum_of_finite_floats_is_accepted():
    layout = FixedLayout(robot_state_t)
    values = layout.values_of(robot_state_t())
    values[layout.fields["p"]] = [1.7e308, 1.7e308, 0.0]
    data = layout.pack(values)
    assert layout.unpack(data) is None  # the fast check cannot tell, so it defers
    assert receiving.BadInputLog().decode_values("state", layout, data) == tuple(values)
