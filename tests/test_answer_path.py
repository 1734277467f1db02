"""The adapter's fast answer path against the kept reference path: same histories, same tape bytes, same checks."""

from __future__ import annotations

import math

import lcm
import numpy as np
import pytest

from adapter.adapter_loop import AdapterLoop, AdapterLoopConfig
from adapter.answering import HistoryBuffer, ReferenceHistoryBuffer
from adapter.lcm_bridge import AdapterLink, RobotStateSample, encode_tape, encode_tape_message
from adapter.policy import Observation, PolicyOutput, PolicyStatus, TapeSource
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t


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


class FixedTapePolicy:
    """Answers every state with the same tape."""

    def __init__(self, tape: np.ndarray) -> None:
        self.tape = tape

    def reset(self) -> None:
        pass

    def act(self, observation: Observation) -> PolicyOutput:
        return PolicyOutput(self.tape.copy(), PolicyStatus(), TapeSource.DMDC_MPC)


def _tape_sent_for(tape: np.ndarray) -> tuple[command_tape_t, adapter_status_t, int]:
    """The tape and status the loop publishes for one answered state, and its count of non-finite tapes."""
    memq = lcm.LCM("memq://")
    sent: list = []
    memq.subscribe(channels.ADAPTER_TAPE, lambda _c, data: sent.append(command_tape_t.decode(data)))
    memq.subscribe(channels.ADAPTER_STATUS, lambda _c, data: sent.append(adapter_status_t.decode(data)))
    loop = AdapterLoop(FixedTapePolicy(tape), lambda **callbacks: AdapterLink("memq://", lcm_handle=memq, **callbacks),
                       AdapterLoopConfig(), log=lambda _: None)
    memq.publish(channels.ADAPTER_STATE, robot_state_t().encode())
    loop.serve_once(0.1)
    while memq.handle_timeout(0):
        pass
    tape_message, status = sent
    return tape_message, status, loop.stats.non_finite_tapes


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_tape_goes_out_as_zeros_flagged_nan_seen(bad: float) -> None:
    tape = np.full((10, 3), 0.1)
    tape[4, 2] = bad
    sent, status, non_finite = _tape_sent_for(tape)
    assert np.array_equal(sent.delta_u, np.zeros((10, 3))) and sent.policy == command_tape_t.POLICY_ZERO
    assert status.flags & adapter_status_t.FLAG_NAN_SEEN and non_finite == 1


def test_a_finite_tape_whose_sum_overflows_goes_out_unchanged() -> None:
    tape = np.full((10, 3), 1e308)
    sent, status, non_finite = _tape_sent_for(tape)
    assert np.array_equal(sent.delta_u, tape) and sent.policy == command_tape_t.POLICY_DMDC_MPC
    assert not status.flags & adapter_status_t.FLAG_NAN_SEEN and non_finite == 0
