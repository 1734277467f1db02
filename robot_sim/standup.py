"""Stand-up from rest and fall detection (the two ends of every episode)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.constants import GRAVITY_MPS2, NUM_LEGS, SIDE_SIGN
from robot_sim.kinematics import LegGeometry
from robot_sim.leg_control import LegCommand
from robot_sim.swing import smooth_step


@dataclass(frozen=True)
class StandUpConfig:
    """Feet ramped from where they rest to below the hips at body height (FSM_State_StandUp)."""

    ramp_s: float = 0.5
    settle_s: float = 0.3
    kp_cartesian_npm: float = 500.0
    kd_cartesian_nspm: float = 8.0
    body_height_m: float = 0.29
    supported_mass_kg: float = 9.0  # weight shared by the four feet as feed-forward


class StandUp:
    """Cartesian stand-up controller; `done` after ramp and settle."""

    def __init__(self, config: StandUpConfig, geometry: LegGeometry, control_dt_s: float):
        self.config = config
        self.dt = control_dt_s
        lateral = SIDE_SIGN * (geometry.abad_link_m + geometry.knee_y_offset_m)
        self.target = np.stack([np.zeros(NUM_LEGS), lateral, np.full(NUM_LEGS, -config.body_height_m)], axis=1)
        self.reset(None)

    def reset(self, start_positions: np.ndarray | None) -> None:
        """Begin from the feet's current leg-frame positions."""
        self.start = start_positions
        self.elapsed = 0.0

    @property
    def done(self) -> bool:
        """Whether the ramp and the settling time are over."""
        return self.elapsed >= self.config.ramp_s + self.config.settle_s

    def step(self, foot_position_leg: np.ndarray) -> LegCommand:
        """Leg command for one control tick."""
        if self.start is None:
            self.start = foot_position_leg.copy()
        s = min(self.elapsed / self.config.ramp_s, 1.0)
        blend, dblend, _ = smooth_step(np.array(s))
        command = LegCommand.zeros()
        command.p_des = self.start + blend * (self.target - self.start)
        command.v_des = (dblend / self.config.ramp_s) * (self.target - self.start) * (s < 1.0)
        command.kp_cartesian[:] = self.config.kp_cartesian_npm
        command.kd_cartesian[:] = self.config.kd_cartesian_nspm
        command.force_ff[:, 2] = -blend * self.config.supported_mass_kg * GRAVITY_MPS2 / NUM_LEGS
        self.elapsed += self.dt
        return command


@dataclass(frozen=True)
class FallConfig:
    """When an episode counts as a fall (Mini Cheetah locomotion safety limits, plus height)."""

    max_roll_pitch_deg: float = 40.0
    min_trunk_height_m: float = 0.12


def fall_reason(config: FallConfig, position: np.ndarray, R_wb: np.ndarray, trunk_on_ground: bool) -> str | None:
    """Why the robot counts as fallen, or None."""
    tilt_ok = R_wb[2, 2] > math.cos(math.radians(config.max_roll_pitch_deg))
    if tilt_ok and position[2] >= config.min_trunk_height_m and not trunk_on_ground:
        return None  # the common case, decided without trigonometry
    roll = np.degrees(np.arctan2(R_wb[2, 1], R_wb[2, 2]))
    pitch = np.degrees(-np.arcsin(np.clip(R_wb[2, 0], -1.0, 1.0)))
    if abs(roll) > config.max_roll_pitch_deg:
        return f"roll {roll:.0f} deg beyond {config.max_roll_pitch_deg:.0f} deg"
    if abs(pitch) > config.max_roll_pitch_deg:
        return f"pitch {pitch:.0f} deg beyond {config.max_roll_pitch_deg:.0f} deg"
    if position[2] < config.min_trunk_height_m:
        return f"trunk height {position[2]:.3f} m below {config.min_trunk_height_m} m"
    if trunk_on_ground:
        return "trunk touched the ground"
    if not np.all(np.isfinite(position)):
        return "simulation state is not finite"
    return None
