"""Operator watchdog: a robot whose operator falls silent ramps its command to zero and trots in place.

Armed by the first operator command (before it the command is zero anyway). When no command has
been heard for more than ``operator_timeout_s`` of robot time, the watchdog trips: from the tick
that notices, each axis of the last command falls linearly towards zero at
``operator_stop_deceleration`` (rad/s^2, m/s^2, m/s^2) and stays there, so the gait keeps trotting
in place, as it does under a zero command. A fresh command clears it at once. Only the real-time
robot runs one (the robot loop decides): lockstep keeps its own synchronisation rule, and a
fast-mode clock is not wall time. ``bridge/src/operator_watchdog.cpp`` is the same logic in C++;
tests/test_bridge.py holds the two equal to the bit. Pure logic: robot time is an argument.
"""

from __future__ import annotations

import math

import numpy as np

from robot_sim.command_mux import COMMAND_SIZE
from robot_sim.safety import SafetyConfig

MICROSECONDS_PER_SECOND = 1_000_000


class OperatorWatchdog:
    """Says, each tick, which operator command to run: the latest one, or the ramp to zero after a silence."""

    def __init__(self, config: SafetyConfig, enabled: bool = True):
        self.timeout_us = round(config.operator_timeout_s * MICROSECONDS_PER_SECOND)
        self.deceleration = tuple(float(value) for value in config.operator_stop_deceleration)
        self.enabled = enabled and self.timeout_us > 0
        self.heard_us: int | None = None  # robot time the latest command was heard (None: not armed yet)
        self.tripped = False
        self.trips = 0  # times it tripped this run
        self.longest_silence_us = 0  # longest robot time between two commands heard, us
        self._tripped_us = 0
        self._last_command = (0.0,) * COMMAND_SIZE

    def heard(self, now_us: int) -> None:
        """An operator command arrived at robot time ``now_us``: armed, and cleared if it had tripped."""
        if self.heard_us is not None:
            self.longest_silence_us = max(self.longest_silence_us, now_us - self.heard_us)
        self.heard_us = now_us
        self.tripped = False

    def command(self, operator: np.ndarray, now_us: int) -> np.ndarray:
        """The operator command to run at robot time ``now_us``: ``operator`` itself, or its ramp to zero."""
        if not self.enabled or self.heard_us is None:
            return operator
        if now_us - self.heard_us <= self.timeout_us:
            return operator
        if not self.tripped:
            self.tripped, self.trips, self._tripped_us = True, self.trips + 1, now_us
            self._last_command = tuple(float(value) for value in operator)
        return np.array(ramp_to_zero(self._last_command, self.deceleration,
                                     (now_us - self._tripped_us) / MICROSECONDS_PER_SECOND))


def ramp_to_zero(start: tuple[float, ...], deceleration: tuple[float, ...], elapsed_s: float) -> list[float]:
    """Each axis of ``start`` moved towards zero by ``deceleration * elapsed_s``, stopping at zero."""
    return [math.copysign(max(abs(value) - rate * elapsed_s, 0.0), value)
            for value, rate in zip(start, deceleration)]


def seconds_to_stop(command: np.ndarray, config: SafetyConfig) -> float:
    """Robot time from the last command heard to a zero command: the timeout plus the slowest axis's ramp."""
    ramps = [abs(float(value)) / rate for value, rate in zip(command, config.operator_stop_deceleration)]
    return config.operator_timeout_s + max(ramps)
