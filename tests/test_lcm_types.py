"""Contract tests of the LCM messages: committed Python matches lcm-gen, round trips, bad bytes."""

from __future__ import annotations

import pathlib
import re
import struct

import numpy as np
import pytest

from lcm_types import channels, wire
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t
from robot_sim import constants
from tools.operate import gen_lcm_types

SEED = 20240607
VARIABLE_LENGTH = 5
SCALAR_MAKERS = {
    "double": lambda rng: float(rng.normal()),
    "int64_t": lambda rng: int(rng.integers(-(2**62), 2**62)),
    "int32_t": lambda rng: int(rng.integers(-(2**31), 2**31)),
    "int8_t": lambda rng: int(rng.integers(-128, 128)),
    "boolean": lambda rng: bool(rng.integers(2)),
}


def _nested(shape: list[int], make) -> object:
    """A nested list of ``shape`` filled by ``make()``, or a scalar for an empty shape."""
    if not shape:
        return make()
    return [_nested(shape[1:], make) for _ in range(shape[0])]


def _filled(message_type: type, rng: np.random.Generator) -> object:
    """A message with every field set to a random value of its type."""
    message = message_type()
    count_fields = {d for dims in message_type.__dimensions__ for d in dims or () if isinstance(d, str)}
    for slot, type_name, dims in zip(message_type.__slots__, message_type.__typenames__, message_type.__dimensions__):
        if slot in count_fields:
            setattr(message, slot, VARIABLE_LENGTH)
            continue
        shape = [VARIABLE_LENGTH if isinstance(d, str) else d for d in dims or ()]
        setattr(message, slot, _nested(shape, lambda: SCALAR_MAKERS[type_name](rng)))
    return message


def _as_lists(value: object) -> object:
    """Tuples (as decoded) and lists (as built) compared alike."""
    if isinstance(value, (list, tuple)):
        return [_as_lists(item) for item in value]
    return value


def test_committed_python_matches_lcm_gen(tmp_path: pathlib.Path) -> None:
    fresh = gen_lcm_types.generate_python(tmp_path)
    committed = gen_lcm_types.PYTHON_PACKAGE_DIR
    fresh_files = sorted(path.name for path in fresh.glob("*.py"))
    assert fresh_files == sorted(path.name for path in committed.glob("*.py")), "run: python -m tools.operate.gen_lcm_types"
    for name in fresh_files:
        assert (fresh / name).read_bytes() == (committed / name).read_bytes(), f"{name} is stale: python -m tools.operate.gen_lcm_types"


def test_every_lcm_file_is_registered_in_wire() -> None:
    names = {path.stem for path in gen_lcm_types.lcm_sources()}
    assert names == {message_type.__name__ for message_type in wire.MESSAGE_TYPES}
    assert set(wire.CHANNEL_MESSAGE_TYPES) == set(channels.ALL_CHANNELS)
    assert len({wire.fingerprint(t) for t in wire.MESSAGE_TYPES}) == len(wire.MESSAGE_TYPES)


@pytest.mark.parametrize("message_type", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_message_starts_with_utime_and_sequence(message_type: type) -> None:
    assert list(message_type.__slots__[:2]) == ["utime", "sequence"]
    assert list(message_type.__typenames__[:2]) == ["int64_t", "int64_t"]


@pytest.mark.parametrize("message_type", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_no_nested_types(message_type: type) -> None:
    # lcm-gen writes "import cheetah_lcm" for a nested type, which breaks "lcm_types.cheetah_lcm".
    assert set(message_type.__typenames__) <= set(SCALAR_MAKERS)


@pytest.mark.parametrize("source", gen_lcm_types.lcm_sources(), ids=lambda p: p.name)
def test_every_field_has_a_comment(source: pathlib.Path) -> None:
    body = source.read_text().split("{", 1)[1]
    fields = [line.strip() for line in body.splitlines() if re.match(r"\s*(?!const\b|//)\w+\s+\w+.*;", line)]
    message_type = next(t for t in wire.MESSAGE_TYPES if t.__name__ == source.stem)
    assert len(fields) == len(message_type.__slots__), f"field lines of {source.name} not all parsed"
    uncommented = [line for line in fields if "//" not in line]
    assert not uncommented, f"{source.name}: fields without unit/frame comment: {uncommented}"


def test_leg_order_and_sizes_match_robot_constants() -> None:
    assert robot_state_t.NUM_LEGS == constants.NUM_LEGS
    legs = [robot_state_t.LEG_FR, robot_state_t.LEG_FL, robot_state_t.LEG_HR, robot_state_t.LEG_HL]
    assert legs == [constants.LEG_NAMES.index(name) for name in ("FR", "FL", "HR", "HL")]
    dimensions = dict(zip(robot_state_t.__slots__, robot_state_t.__dimensions__))
    assert dimensions["contact_phase"] == [robot_state_t.NUM_LEGS]
    assert dimensions["command_total"] == [robot_state_t.COMMAND_SIZE]
    assert command_tape_t.__dimensions__[-1] == ["num_steps", command_tape_t.COMMAND_SIZE]


@pytest.mark.parametrize("message_type", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_round_trip(message_type: type) -> None:
    original = _filled(message_type, np.random.default_rng(SEED))
    decoded, reason = wire.decode_or_none(message_type, original.encode())
    assert reason is None
    for slot in message_type.__slots__:
        assert _as_lists(getattr(decoded, slot)) == _as_lists(getattr(original, slot)), slot


@pytest.mark.parametrize("message_type", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_truncated_message_raises_and_is_rejected(message_type: type) -> None:
    encoded = _filled(message_type, np.random.default_rng(SEED)).encode()
    for length in range(len(encoded)):
        with pytest.raises((struct.error, ValueError)):
            message_type.decode(encoded[:length])
        message, reason = wire.decode_or_none(message_type, encoded[:length])
        assert message is None and reason, length


@pytest.mark.parametrize("message_type", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_random_bytes_raise_and_are_rejected(message_type: type) -> None:
    rng = np.random.default_rng(SEED)
    body_length = len(message_type().encode()) - wire.FINGERPRINT_BYTES
    for length in range(0, 2 * body_length + 16, 3):
        noise = rng.bytes(length)
        with pytest.raises((struct.error, ValueError)):
            message_type.decode(noise)
        assert wire.decode_or_none(message_type, noise)[0] is None
        if length != body_length:  # right fingerprint, body of the wrong size
            assert wire.decode_or_none(message_type, wire.fingerprint(message_type) + noise)[0] is None


def test_wire_rejects_what_lcm_gen_accepts() -> None:
    tape = _filled(command_tape_t, np.random.default_rng(SEED))
    encoded = tape.encode()
    assert command_tape_t.decode(encoded + b"\0").num_steps == VARIABLE_LENGTH  # lcm-gen ignores trailing bytes
    assert "trailing" in wire.decode_or_none(command_tape_t, encoded + b"\0")[1]
    tape.num_steps, tape.delta_u = -3, []
    assert "negative length" in wire.decode_or_none(command_tape_t, tape.encode())[1]
    state = robot_state_t()
    state.vBody = [0.0, float("nan"), 0.0]
    assert "vBody" in wire.decode_or_none(robot_state_t, state.encode())[1]
    assert wire.decode_or_none(robot_state_t, state.encode(), require_finite=False)[0] is not None
    assert "got command_tape_t" in wire.decode_or_none(robot_state_t, encoded)[1]


def test_bad_message_counter() -> None:
    counter = wire.BadMessageCounter()
    assert counter.decode(channels.ADAPTER_TAPE, command_tape_t, b"garbage") is None
    assert counter.decode(channels.ADAPTER_TAPE, command_tape_t, command_tape_t().encode()) is not None
    counter.record(channels.ADAPTER_STATE, "made up")
    assert counter.total == 2 and counter.counts[channels.ADAPTER_TAPE] == 1
    assert "adapter_state: 1 bad, last: made up" in counter.summary()
