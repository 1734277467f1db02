"""Whether the operator command is changing, for the DMDc-MPC's command-change rate limit."""

from __future__ import annotations

import numpy as np


def as_floats(command) -> tuple[float, ...]:
    """A command as plain floats (the watches compare a 3-vector each tick; numpy costs microseconds there).

    A tuple is taken as already converted (the framework policy converts the tick's command once for both watches).
    """
    if isinstance(command, tuple):
        return command
    return tuple(np.asarray(command, dtype=float).tolist())


def moved(command: tuple[float, ...], previous: tuple[float, ...], tolerance: float) -> bool:
    """Whether any component moved by more than ``tolerance`` (NaN does not count, as with numpy's compare)."""
    return any(abs(now - before) > tolerance for now, before in zip(command, previous))


class CommandChangeWatch:
    """Whether the operator command changed within ``hold_s`` (``solve``'s ``command_changing``).

    The first command of a run is not a change: the robot starts on it while the harm guard settles,
    so runs under one constant command (Figure 6) never see the command-change rate.
    """

    def __init__(self, hold_s: float, tolerance: float) -> None:  # tolerance: rad/s, m/s of a change
        if hold_s < 0.0:
            raise ValueError(f"command_change_hold_s must not be negative, got {hold_s}")
        self.hold_s, self.tolerance = hold_s, tolerance
        self.reset()

    def reset(self) -> None:
        """Start of a run: no command seen yet."""
        self._command: tuple[float, ...] | None = None
        self._changed_s = -np.inf

    def changing(self, time_s: float, command: np.ndarray) -> bool:
        """Record the command at ``time_s``; True while its last change is less than ``hold_s`` old."""
        command = as_floats(command)
        if self._command is not None and moved(command, self._command, self.tolerance):
            self._changed_s = time_s
        self._command = command
        return time_s - self._changed_s < self.hold_s

