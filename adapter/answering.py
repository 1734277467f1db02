"""Which robot states the adapter answers, and the recent-state history a policy sees.

The adapter answers the first state of every adapter period of robot time (slot
``utime // period``): at 500 Hz and 50 Hz that is every 10th state, the same states at which a
lockstep robot waits. A state with the sequence already answered (a lockstep resend, or a
duplicate) is a repeat: it gets the same tape again and must not advance any filter. A state
numbered 0, or one whose time jumps back by more than ``restart_gap_us``, means the robot
restarted; an older state otherwise, or one stamped before the newest (time going back by less
than the restart gap), is out of order and ignored, so the history stays in time order. Pure logic, no clock.
"""

from __future__ import annotations

import enum

import numpy as np

from adapter.lcm_bridge import RobotStateSample
from adapter.policy import COMMAND_SIZE, NUM_LEGS, StateHistory

MICROSECONDS_PER_SECOND = 1_000_000


class Arrival(enum.Enum):
    """What one received state means for the adapter loop."""

    NEW_TICK = "new_tick"  # answer it: run the policy, publish a new tape
    REPEAT = "repeat"  # answer it with the last tape again
    RESTART = "restart"  # the robot started over: reset, then answer it as a new tick
    INTERMEDIATE = "intermediate"  # between answered states: history only
    OUT_OF_ORDER = "out_of_order"  # older than what was seen: ignore


class AnswerSchedule:
    """Classifies arriving states and counts sequence gaps."""

    def __init__(self, period_us: int, restart_gap_us: int):
        if period_us <= 0:
            raise ValueError(f"adapter period must be positive, got {period_us} us")
        self.period_us, self.restart_gap_us = period_us, restart_gap_us
        self.sequence_gaps = 0
        self.reset()

    def reset(self) -> None:
        """Forget the robot run (the gap counter is kept)."""
        self._answered: RobotStateSample | None = None
        self._last_sequence: int | None = None
        self._last_utime = 0

    def classify(self, sample: RobotStateSample) -> Arrival:
        """Classify ``sample`` and update what has been seen."""
        answered = self._answered
        if answered is not None and (sample.sequence, sample.utime) == (answered.sequence, answered.utime):
            return Arrival.REPEAT
        if self._last_sequence is not None and self._restarted(sample):
            self.reset()
            self._see(sample)
            self._answered = sample
            return Arrival.RESTART
        if self._last_sequence is not None and (sample.sequence <= self._last_sequence
                                                or sample.utime < self._last_utime):
            return Arrival.OUT_OF_ORDER
        self._see(sample)
        if answered is None or sample.utime // self.period_us > answered.utime // self.period_us:
            self._answered = sample
            return Arrival.NEW_TICK
        return Arrival.INTERMEDIATE

    def _restarted(self, sample: RobotStateSample) -> bool:
        """A first state of a run, or a jump back in time."""
        went_back = sample.utime + self.restart_gap_us < self._last_utime
        return went_back or (sample.sequence == 0 and self._last_sequence > 0)

    def _see(self, sample: RobotStateSample) -> None:
        """Note the newest state and count skipped sequence numbers."""
        if self._last_sequence is not None and sample.sequence > self._last_sequence + 1:
            self.sequence_gaps += sample.sequence - self._last_sequence - 1
        self._last_sequence, self._last_utime = sample.sequence, sample.utime


class ReferenceHistoryBuffer:
    """The last ``capacity`` states in modulo-indexed ring arrays: the reference ``HistoryBuffer`` is tested against."""

    rows_per_capacity = 1  # array rows allocated per kept state

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"history capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        rows = self.rows_per_capacity * capacity
        self._time_s = np.zeros(rows)
        self._command_operator = np.zeros((rows, COMMAND_SIZE))
        self._command_total = np.zeros((rows, COMMAND_SIZE))
        self._contact_phase = np.zeros((rows, NUM_LEGS))
        self._velocity = np.zeros((rows, COMMAND_SIZE))
        self._fields = (self._time_s, self._command_operator, self._command_total, self._contact_phase, self._velocity)
        self.clear()

    def clear(self) -> None:
        """Drop all states."""
        self._count = 0
        self._next = 0

    def _write(self, index: int, sample: RobotStateSample) -> None:
        """Put ``sample`` in row ``index``."""
        self._time_s[index] = sample.utime / MICROSECONDS_PER_SECOND
        self._command_operator[index] = sample.command_operator
        self._command_total[index] = sample.command_total
        self._contact_phase[index] = sample.contact_phase
        self._velocity[index] = sample.velocity

    def append(self, sample: RobotStateSample) -> None:
        """Add the newest state (overwriting the oldest when full)."""
        self._write(self._next, sample)
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def history(self) -> StateHistory:
        """Copies of the kept states, oldest first."""
        order = (np.arange(self._count) + self._next - self._count) % self.capacity
        return StateHistory(*(values[order] for values in self._fields))


class HistoryBuffer(ReferenceHistoryBuffer):
    """The last ``capacity`` states, turned into a ``StateHistory`` on demand (one slice copy per field).

    The states are written one after another into arrays twice the capacity long; when the end
    is reached the newest ``capacity - 1`` rows move to the front (once every ``capacity + 1``
    states), so the kept states are always one contiguous slice. Same histories as
    ``ReferenceHistoryBuffer``, without its index arithmetic and fancy indexing on the answer path.
    """

    rows_per_capacity = 2

    def append(self, sample: RobotStateSample) -> None:
        """Add the newest state (dropping the oldest when full)."""
        if self._next == len(self._time_s):
            kept = self.capacity - 1
            for values in self._fields:
                values[:kept] = values[self._next - kept:self._next]
            self._next, self._count = kept, min(self._count, kept)
        self._write(self._next, sample)
        self._next += 1
        self._count = min(self._count + 1, self.capacity)

    def history(self) -> StateHistory:
        """Copies of the kept states, oldest first."""
        kept = slice(self._next - self._count, self._next)
        return StateHistory(*(values[kept].copy() for values in self._fields))
