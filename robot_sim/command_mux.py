"""Command mux: u_tot = u + delta_u, with delta_u played from the adapter's latest tape.

Step k of a tape applies during [answers_utime + k * step_s, answers_utime + (k + 1) * step_s)
on the robot clock (the robot's own utime in microseconds), so the robot needs nothing of the
adapter's clock. The tick stamped answers_utime has already run when the answer arrives, so step 0
plays for one control tick less than step_s: the one-tick latency of any answer to a state. The latest accepted tape keeps playing while the next one is late; once the
robot clock passes its last step the tape expires and the robot runs on u alone. Tapes with
non-finite values, |delta_u| beyond the configured limit, too many steps, a bad step length or a
start in the robot's future are rejected and counted. Pure logic: no LCM, no wall clock.
"""

from __future__ import annotations

import collections
import enum
import math
from dataclasses import dataclass

import numpy as np

COMMAND_SIZE = 3  # [omega_z rad/s, v_x m/s, v_y m/s]
NO_TAPE = -1  # tape_sequence and tape_step when nothing is played
MICROSECONDS_PER_SECOND = 1_000_000


@dataclass(frozen=True)
class CommandMuxConfig:
    """Limits on accepted tapes."""

    max_delta_u: tuple[float, float, float] = (1.0, 0.6, 0.4)  # largest |delta_u| per component: rad/s, m/s, m/s
    max_tape_steps: int = 200  # tapes longer than this are rejected (command_tape_t.MAX_STEPS)
    max_step_s: float = 1.0  # longest accepted tape step, s


@dataclass(frozen=True)
class CommandTape:
    """An adapter tape as the robot sees it (decoded from command_tape_t)."""

    sequence: int  # tape number; a repeated answer keeps the number
    answers_sequence: int  # robot_state_t.sequence this tape answers
    answers_utime: int  # robot clock of that state, us: start of step 0
    step_s: float  # length of one step, s
    delta_u: np.ndarray  # (N, 3) offsets [rad/s, m/s, m/s], heading frame
    policy: int = 0  # command_tape_t.POLICY_* that made it


class TapeOutcome(enum.Enum):
    """What the mux did with an offered tape."""

    ACCEPTED = "accepted"
    DUPLICATE = "duplicate"  # same tape again (answer to a resent state): ignored, not an error
    STALE = "stale"  # answers an older state than the tape being played
    FROM_FUTURE = "from_future"  # starts after the robot's current time
    NON_FINITE = "non_finite"
    BEYOND_LIMIT = "beyond_limit"
    TOO_MANY_STEPS = "too_many_steps"
    BAD_STEP = "bad_step"
    BAD_SHAPE = "bad_shape"


VALIDATION_FAILURES = frozenset({TapeOutcome.NON_FINITE, TapeOutcome.BEYOND_LIMIT, TapeOutcome.TOO_MANY_STEPS,
                                 TapeOutcome.BAD_STEP, TapeOutcome.BAD_SHAPE})


@dataclass(frozen=True)
class MuxOutput:
    """The command of one control tick and where it came from."""

    command_total: np.ndarray  # (3,) u + delta_u
    delta_u: np.ndarray  # (3,) zeros unless a tape plays
    tape_sequence: int  # tape being played, NO_TAPE if none
    tape_step: int  # index into its delta_u, NO_TAPE if none
    tape_playing: bool
    tape_expired: bool  # the last tape ran out and no newer one came
    tape_rejected: bool  # the last tape offered failed validation


class CommandMux:
    """Plays the adapter's tapes on top of the operator command."""

    def __init__(self, config: CommandMuxConfig | None = None):
        self.config = config or CommandMuxConfig()
        self._limit = np.asarray(self.config.max_delta_u, dtype=float)
        if self._limit.shape != (COMMAND_SIZE,) or np.any(self._limit < 0.0):
            raise ValueError(f"max_delta_u must be 3 non-negative limits, got {self.config.max_delta_u}")
        self.outcomes: collections.Counter[TapeOutcome] = collections.Counter()
        self.expirations = 0
        self.reset()

    def reset(self) -> None:
        """Forget the current tape (counters are kept)."""
        self._tape: CommandTape | None = None
        self._step_us = 0
        self._expired = False
        self._last_rejected = False

    @property
    def current_tape(self) -> CommandTape | None:
        """The tape being played, or None."""
        return self._tape

    def offer(self, tape: CommandTape, now_us: int) -> TapeOutcome:
        """Validate ``tape`` at robot time ``now_us`` and make it current if it is good and newer."""
        outcome = self._check(tape, now_us)
        self.outcomes[outcome] += 1
        if outcome in VALIDATION_FAILURES:
            self._last_rejected = True
        if outcome is TapeOutcome.ACCEPTED:
            self._tape = tape
            self._step_us = round(tape.step_s * MICROSECONDS_PER_SECOND)
            self._expired = False
            self._last_rejected = False
        return outcome

    def _check(self, tape: CommandTape, now_us: int) -> TapeOutcome:
        """Why ``tape`` cannot be played, or ACCEPTED / DUPLICATE."""
        delta = np.asarray(tape.delta_u, dtype=float)
        if delta.ndim != 2 or delta.shape[1] != COMMAND_SIZE:
            return TapeOutcome.BAD_SHAPE
        if delta.shape[0] > self.config.max_tape_steps:
            return TapeOutcome.TOO_MANY_STEPS
        # array methods and math.isfinite, not np.all/np.any/np.isfinite on a scalar: those wrappers cost
        # microseconds each, and this runs on the lockstep answer path (same outcomes)
        if not math.isfinite(tape.step_s) or not 0.0 < tape.step_s <= self.config.max_step_s:
            return TapeOutcome.BAD_STEP
        if round(tape.step_s * MICROSECONDS_PER_SECOND) < 1:
            return TapeOutcome.BAD_STEP
        if not np.isfinite(delta).all():
            return TapeOutcome.NON_FINITE
        if (np.abs(delta) > self._limit).any():
            return TapeOutcome.BEYOND_LIMIT
        if tape.answers_utime > now_us:
            return TapeOutcome.FROM_FUTURE
        current = self._tape
        if current is not None:
            if (tape.answers_utime, tape.sequence) == (current.answers_utime, current.sequence):
                return TapeOutcome.DUPLICATE
            if tape.answers_utime < current.answers_utime:
                return TapeOutcome.STALE
        return TapeOutcome.ACCEPTED

    def command(self, command_operator: np.ndarray, now_us: int) -> MuxOutput:
        """The command for the control tick starting at robot time ``now_us``."""
        command_operator = np.asarray(command_operator, dtype=float)
        delta = np.zeros(COMMAND_SIZE)
        tape_sequence = tape_step = NO_TAPE
        tape = self._tape
        if tape is not None:
            step = (now_us - tape.answers_utime) // self._step_us
            if step >= len(tape.delta_u):
                self._tape = None
                self._expired = True
                self.expirations += 1
            elif step >= 0:
                delta = np.array(tape.delta_u[step], dtype=float)
                tape_sequence, tape_step = tape.sequence, int(step)
        playing = tape_step != NO_TAPE
        return MuxOutput(command_operator + delta, delta, tape_sequence, tape_step, playing,
                         self._expired, self._last_rejected)

    def rejection_counts(self) -> dict[str, int]:
        """Offered tapes that were not played, by outcome name (duplicates excluded)."""
        skip = (TapeOutcome.ACCEPTED, TapeOutcome.DUPLICATE)
        return {outcome.value: count for outcome, count in sorted(self.outcomes.items(), key=lambda i: i[0].value)
                if outcome not in skip}
