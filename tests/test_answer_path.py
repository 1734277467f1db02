"""The adapter's fast answer path against the kept reference path: same histories, same tape bytes."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.answering import HistoryBuffer, ReferenceHistoryBuffer
from adapter.lcm_bridge import RobotStateSample, encode_tape, encode_tape_message
from lcm_types.cheetah_lcm import command_tape_t


def random_sample(random: np.random.Generator, sequence: int) -> RobotStateSample:
    """A state with random numbers in every field a history keeps."""
    vector = lambda size=3: random.normal(size=size)  # noqa: E731 - a short local maker
    return RobotStateSample(sequence * 2000, sequence, vector(), vector(), vector(), vector(), vector(), vector(),
                            random.uniform(size=4), vector(), vector(), True, False, False)


@pytest.mark.parametrize("capacity", [1, 2, 7, 200])
def test_history_buffer_equals_the_reference_through_wraps_and_clears(capacity: int) -> None:
    random = np.random.default_rng(capacity)
    fast, reference = HistoryBuffer(capacity), ReferenceHistoryBuffer(capacity)
    since_clear = 0
    for sequence in range(5 * capacity + 3):
        if sequence == 3 * capacity + 1:
            fast.clear(), reference.clear()
            since_clear = 0
        sample = random_sample(random, sequence)
        fast.append(sample), reference.append(sample)
        since_clear += 1
        got, want = fast.history(), reference.history()
        assert len(got) == len(want) == min(capacity, since_clear)
        assert got.time_s[-1] == sample.utime / 1e6
        for field in ("time_s", "command_operator", "command_total", "contact_phase", "velocity"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
            assert getattr(got, field).flags.c_contiguous


def test_a_history_is_a_copy_that_later_states_do_not_change() -> None:
    random = np.random.default_rng(0)
    buffer = HistoryBuffer(3)
    for sequence in range(3):
        buffer.append(random_sample(random, sequence))
    kept = buffer.history()
    before = kept.velocity.copy()
    for sequence in range(3, 12):
        buffer.append(random_sample(random, sequence))
    np.testing.assert_array_equal(kept.velocity, before)


@pytest.mark.parametrize("steps", [0, 1, 10, command_tape_t.MAX_STEPS])
def test_tape_bytes_equal_the_generated_encoder(steps: int) -> None:
    random = np.random.default_rng(steps)
    answered = random_sample(random, 1234)
    for source in (0, 1, 2):
        delta_u = random.normal(size=(steps, 3)) * 10.0 ** random.integers(-300, 300, size=(steps, 3))
        args = (int(random.integers(0, 2**62)), int(random.integers(0, 2**31)), answered, 0.02, delta_u, source)
        data = encode_tape(*args)
        assert data == encode_tape_message(*args)
        decoded = command_tape_t.decode(data)
        assert decoded.num_steps == steps and np.array_equal(np.reshape(decoded.delta_u, (steps, 3)), delta_u)


def test_a_too_long_tape_is_refused_by_both_encoders() -> None:
    answered = random_sample(np.random.default_rng(0), 1)
    for encoder in (encode_tape, encode_tape_message):
        with pytest.raises(ValueError, match=f"at most {command_tape_t.MAX_STEPS} steps"):
            encoder(0, 1, answered, 0.02, np.zeros((command_tape_t.MAX_STEPS + 1, 3)), 0)
