"""The robot's one-struct tape reader against the generated decoder: same tapes, same bad-input counts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t
from lcm_types.receiving import BadInputLog
from robot_sim.lcm_bridge import TAPE_LAYOUT, decode_tape, tape_from_values


def tape_bytes(random: np.random.Generator, steps: int, huge: bool = False) -> bytes:
    """A generated-class encoding of a random tape."""
    message = command_tape_t()
    message.utime, message.sequence = int(random.integers(0, 2**62)), int(random.integers(0, 2**31))
    message.answers_sequence, message.answers_utime = int(random.integers(0, 2**31)), int(random.integers(0, 2**62))
    message.step_s, message.policy, message.num_steps = 0.02, int(random.integers(0, 3)), steps
    delta_u = random.uniform(0.5, 1.5, size=(steps, 3)) * 1e308 if huge else random.normal(size=(steps, 3))
    message.delta_u = delta_u.tolist()
    return message.encode()


def both_ways(data: bytes):
    """(fast tape, reference tape, fast counts, reference counts) of one packet; a tape is None when refused."""
    fast_log, reference_log = BadInputLog(), BadInputLog()
    values = fast_log.decode_values(channels.ADAPTER_TAPE, TAPE_LAYOUT, data)
    message = reference_log.decode(channels.ADAPTER_TAPE, command_tape_t, data)
    return (None if values is None else tape_from_values(values), None if message is None else decode_tape(message),
            fast_log.counts, reference_log.counts)


@pytest.mark.parametrize("steps", [0, 1, 10, 200])
def test_good_tapes_read_the_same_both_ways(steps: int) -> None:
    random = np.random.default_rng(steps)
    for _ in range(20):
        fast, reference, fast_counts, reference_counts = both_ways(tape_bytes(random, steps))
        assert TAPE_LAYOUT.unpack(tape_bytes(random, steps)) is not None
        assert (fast.sequence, fast.answers_sequence, fast.answers_utime, fast.step_s, fast.policy) == (
            reference.sequence, reference.answers_sequence, reference.answers_utime, reference.step_s,
            reference.policy)
        assert fast.delta_u.shape == reference.delta_u.shape == (steps, 3)
        np.testing.assert_array_equal(fast.delta_u, reference.delta_u)
        assert not fast_counts and not reference_counts


def test_an_overflowing_sum_of_finite_values_is_still_accepted() -> None:
    data = tape_bytes(np.random.default_rng(0), 10, huge=True)
    assert not math.isfinite(sum(TAPE_LAYOUT.values_of(command_tape_t.decode(data))[-1]))
    fast, reference, fast_counts, _ = both_ways(data)
    assert fast is not None and reference is not None and not fast_counts
    np.testing.assert_array_equal(fast.delta_u, reference.delta_u)


def _bad_packets() -> dict[str, bytes]:
    good = tape_bytes(np.random.default_rng(1), 10)
    nan = command_tape_t.decode(good)
    nan.delta_u = [[math.nan, 0.0, 0.0]] + [list(row) for row in nan.delta_u[1:]]
    negative = bytearray(good)
    negative[8 + 44:8 + 48] = (-1).to_bytes(4, "big", signed=True)
    return {"empty": b"", "short": good[:20], "truncated": good[:-8], "trailing": good + b"\0",
            "wrong type": bytes(8) + good[8:], "non-finite": nan.encode(), "negative length": bytes(negative)}


@pytest.mark.parametrize("name, data", list(_bad_packets().items()))
def test_bad_packets_are_refused_and_counted_as_the_generated_decoder_does(name: str, data: bytes) -> None:
    fast, reference, fast_counts, reference_counts = both_ways(data)
    assert fast is None and reference is None, name
    assert fast_counts == reference_counts and sum(fast_counts.values()) == 1, (name, fast_counts)
