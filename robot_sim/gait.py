"""Offset-duration gaits of the Mini Cheetah convex MPC, and the paper's contact-phase variable.

A gait cycle has `segments` MPC steps; leg i is in stance from segment offset_i for duration_i
segments. The trot has period 10 x 26 ms = 0.26 s with diagonal pairs (FR, HL) and (FL, HR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GaitConfig:
    """An offset-duration gait, in MPC segments."""

    segments: int = 10
    offsets: tuple[int, int, int, int] = (0, 5, 5, 0)  # FR, FL, HR, HL
    durations: tuple[int, int, int, int] = (5, 5, 5, 5)


class OffsetDurationGait:
    """Gait clock advanced once per control tick; gives stance/swing progress and MPC contact tables."""

    def __init__(self, config: GaitConfig, ticks_per_segment: int):
        if ticks_per_segment <= 0:
            raise ValueError(f"ticks_per_segment must be positive, got {ticks_per_segment}")
        self.segments = config.segments
        self.ticks_per_segment = ticks_per_segment
        self.offsets = np.array(config.offsets, dtype=float) / config.segments
        self.durations = np.array(config.durations, dtype=float) / config.segments
        self._offset_segments = np.array(config.offsets)
        self._duration_segments = np.array(config.durations)
        self._tabulate()
        self.tick = 0

    def _tabulate(self) -> None:
        """Per-tick (period_ticks, 4) tables of the schedule, read-only, so each query is one row lookup."""
        phase = (np.arange(self.period_ticks) / self.period_ticks)[:, None]
        stance = (phase - self.offsets) % 1.0
        in_stance = stance < self.durations
        swing = (phase - self.offsets - self.durations) % 1.0
        swing_duration = 1.0 - self.durations
        mid_swing = self.offsets + self.durations + 0.5 * (1.0 - self.durations)
        self._in_stance = in_stance
        self._stance_progress = np.where(in_stance, stance / self.durations, 0.0)
        self._swing_progress = np.where(swing < swing_duration, swing / np.maximum(swing_duration, 1e-9), 0.0)
        self._contact_phase = (phase - mid_swing) % 1.0
        for table in (self._in_stance, self._stance_progress, self._swing_progress, self._contact_phase):
            table.flags.writeable = False

    @property
    def period_ticks(self) -> int:
        """Control ticks per gait cycle."""
        return self.segments * self.ticks_per_segment

    def reset(self) -> None:
        """Restart the cycle at phase 0."""
        self.tick = 0

    def advance(self) -> None:
        """Move the clock by one control tick."""
        self.tick = (self.tick + 1) % self.period_ticks

    @property
    def phase(self) -> float:
        """Cycle phase in [0, 1)."""
        return self.tick / self.period_ticks

    def stance_progress(self) -> np.ndarray:
        """(4,) progress through stance in [0, 1]; 0 for legs in swing (read-only)."""
        return self._stance_progress[self.tick]

    def swing_progress(self) -> np.ndarray:
        """(4,) progress through swing in [0, 1]; 0 for legs in stance (read-only)."""
        return self._swing_progress[self.tick]

    def in_stance(self) -> np.ndarray:
        """(4,) bool, scheduled stance (read-only)."""
        return self._in_stance[self.tick]

    def contact_phase(self) -> np.ndarray:
        """(4,) the paper's contact phase: 0 at mid-swing, 0.5 at mid-stance, rising linearly, period 1 (read-only)."""
        return self._contact_phase[self.tick]

    def stance_time_s(self, control_dt_s: float) -> np.ndarray:
        """(4,) stance durations in seconds."""
        return self.durations * self.period_ticks * control_dt_s

    def swing_time_s(self, control_dt_s: float) -> np.ndarray:
        """(4,) swing durations in seconds."""
        return (1.0 - self.durations) * self.period_ticks * control_dt_s

    def mpc_contact_table(self, horizon: int) -> np.ndarray:
        """(horizon, 4) scheduled contacts for the MPC steps; step 0 is the current segment.

        Cheetah-Software starts its table at the next segment although the first step's forces
        are applied now; here step j covers [t + j dt_mpc, t + (j + 1) dt_mpc) from the solve time.
        """
        current = self.tick // self.ticks_per_segment
        segments = (np.arange(horizon)[:, None] + current) % self.segments
        return ((segments - self._offset_segments) % self.segments) < self._duration_segments
