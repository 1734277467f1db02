"""Disturbances the experiments need: impulses, a time-varying gravity field, the water box.

All are switched on from the scenario config. Times are seconds of locomotion (t = 0 when the
robot has stood up and starts trotting).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from robot_sim.constants import GRAVITY_MPS2
from robot_sim.payload import WaterBoxConfig


@dataclass(frozen=True)
class ImpulseEvent:
    """An impulse J (N s) applied through the trunk CoM over one physics step, or spread over ``duration_s``.

    ``frame: heading`` gives J in the robot's heading frame at the moment it fires (x forward,
    y left, z up), so a "lateral kick" stays lateral while the robot turns; ``world`` is fixed.
    With ``duration_s`` > 0 the event is a constant push of force J / duration_s (N) for that long,
    its direction fixed in the world at the moment it starts.
    """

    time_s: float
    impulse_ns: tuple[float, float, float]
    frame: Literal["world", "heading"] = "world"
    duration_s: float = 0.0  # s, 0: over one physics step (a kick); > 0: a constant push this long

    def __post_init__(self) -> None:
        if self.duration_s < 0.0:
            raise ValueError(f"impulse duration_s must not be negative, got {self.duration_s} s")


@dataclass(frozen=True)
class GravityConfig:
    """g(t) = base + amplitude sin(2 pi t / period); the paper's Figure 4 uses amplitude (0, 1.5, 0), 3 s.

    With ``cycle_s`` > 0 the sway is on for the first ``on_s`` of every ``cycle_s`` (g = base
    otherwise), so a long run can take turns between disturbances; whole sway periods in ``on_s``
    and ``cycle_s`` start and end the sway where it is zero.
    """

    enabled: bool = False
    base_mps2: tuple[float, float, float] = (0.0, 0.0, -GRAVITY_MPS2)
    amplitude_mps2: tuple[float, float, float] = (0.0, 1.5, 0.0)
    period_s: float = 3.0
    cycle_s: float = 0.0  # s, 0: the sway is always on
    on_s: float = 0.0  # s of each cycle with the sway on


@dataclass(frozen=True)
class DisturbanceConfig:
    """Every disturbance of a scenario."""

    impulses: tuple[ImpulseEvent, ...] = ()
    gravity: GravityConfig = field(default_factory=GravityConfig)
    water_box: WaterBoxConfig = field(default_factory=WaterBoxConfig)


class DisturbanceSchedule:
    """Decides, per physics step, which impulse fires and what gravity is."""

    def __init__(self, config: DisturbanceConfig, physics_dt_s: float):
        gravity = config.gravity
        if gravity.enabled and gravity.period_s <= 0:
            raise ValueError(f"gravity period must be positive, got {gravity.period_s} s")
        if gravity.cycle_s < 0 or not 0 <= gravity.on_s <= max(gravity.cycle_s, 0.0):
            raise ValueError(f"gravity on_s {gravity.on_s} s must lie in [0, cycle_s] and cycle_s "
                             f"{gravity.cycle_s} s must not be negative")
        self.config = config
        self.dt = physics_dt_s
        self._impulses = sorted(config.impulses, key=lambda event: event.time_s)
        self._base = np.array(config.gravity.base_mps2)
        self._amplitude = np.array(config.gravity.amplitude_mps2)
        self.reset()

    def reset(self) -> None:
        """Forget which impulses have fired."""
        self._next_impulse = 0

    @property
    def active(self) -> bool:
        """Whether anything can still happen: a gravity field or an impulse not yet fired."""
        return self.config.gravity.enabled or self._next_impulse < len(self._impulses)

    def gravity(self, time_s: float) -> np.ndarray | None:
        """Gravity vector at time t, or None when the field is constant (not enabled)."""
        gravity = self.config.gravity
        if not gravity.enabled:
            return None
        if gravity.cycle_s > 0 and time_s % gravity.cycle_s >= gravity.on_s:
            return self._base
        return self._base + self._amplitude * np.sin(2 * np.pi * time_s / gravity.period_s)

    def impulse_due(self, time_s: float, yaw_rad: float = 0.0) -> np.ndarray | None:
        """The world-frame impulse to apply during the physics step starting at t, if one is due."""
        due = self.event_due(time_s, yaw_rad)
        return None if due is None else due[0]

    def event_due(self, time_s: float, yaw_rad: float = 0.0) -> tuple[np.ndarray, int] | None:
        """The world-frame impulse due at t and the number of physics steps it is spread over."""
        if self._next_impulse >= len(self._impulses):
            return None
        event = self._impulses[self._next_impulse]
        if time_s + 0.5 * self.dt < event.time_s:
            return None
        self._next_impulse += 1
        impulse = np.array(event.impulse_ns, dtype=float)
        if event.frame == "heading":
            c, s = np.cos(yaw_rad), np.sin(yaw_rad)
            impulse[:2] = (c * impulse[0] - s * impulse[1], s * impulse[0] + c * impulse[1])
        return impulse, max(1, int(round(event.duration_s / self.dt)))
