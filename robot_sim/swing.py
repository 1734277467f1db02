"""Raibert-style footholds and swing-foot trajectories of the Mini Cheetah convex MPC locomotion.

Footholds are re-planned every control tick during swing; the swing path is a smooth step in x, y
and two smooth-step halves up to the swing height and down in z (FootSwingTrajectory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.constants import GRAVITY_MPS2, SIDE_SIGN


@dataclass(frozen=True)
class FootholdConfig:
    """Foothold heuristic and swing shape."""

    lateral_offset_m: float = 0.065  # nominal foothold outboard of the ab/ad pivot
    interleave_y: tuple[float, float, float, float] = (-0.08, 0.08, 0.02, -0.02)
    interleave_gain: float = -0.2  # per m/s of forward speed
    velocity_feedback_gain_s: float = 0.03  # Raibert term on the velocity error
    max_offset_m: float = 0.3  # clip of the Raibert and centrifugal terms
    foothold_height_m: float = -0.003  # world z of the planned foothold
    swing_height_m: float = 0.06


def smooth_step(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic smooth step b(s) = 3s^2 - 2s^3 and its first two derivatives."""
    return 3 * s**2 - 2 * s**3, 6 * s * (1 - s), 6 - 12 * s


class FootholdPlanner:
    """Footholds for the current state and command, re-planned every control tick."""

    def __init__(self, config: FootholdConfig, hip_positions: np.ndarray, stance_time_s: float):
        self.config = config
        self.stance_time = stance_time_s  # Cheetah-Software uses leg 0's stance time for all legs
        self.nominal = hip_positions.copy()
        self.nominal[:, 1] += SIDE_SIGN * config.lateral_offset_m
        self.interleave = np.zeros_like(self.nominal)
        self.interleave[:, 1] = np.array(config.interleave_y) * config.interleave_gain
        self._turn_rate, self._turn_matrix = math.nan, np.eye(3)

    def plan(self, position: np.ndarray, velocity_world: np.ndarray, R_wb: np.ndarray, v_des_body: np.ndarray,
             yaw_rate_des: float, swing_remaining_s: np.ndarray) -> np.ndarray:
        """(4, 3) world-frame footholds."""
        cfg = self.config
        vx_des, vy_des = float(v_des_body[0]), float(v_des_body[1])
        body = (self.nominal + abs(vx_des) * self.interleave) @ self._turn(yaw_rate_des)
        body += swing_remaining_s[:, None] * (vx_des, vy_des, 0.0)  # np.outer, without its overhead
        footholds = body @ R_wb.T
        footholds += position
        (r00, r01, _), (r10, r11, _), _ = R_wb.tolist()
        vx_des_world = r00 * vx_des + r01 * vy_des
        vy_des_world = r10 * vx_des + r11 * vy_des
        vx, vy, _ = velocity_world.tolist()
        centrifugal = 0.5 * float(position[2]) / GRAVITY_MPS2
        gain, limit = cfg.velocity_feedback_gain_s, cfg.max_offset_m
        dx = vx * 0.5 * self.stance_time + gain * (vx - vx_des_world) + centrifugal * vy * yaw_rate_des
        dy = vy * 0.5 * self.stance_time + gain * (vy - vy_des_world) - centrifugal * vx * yaw_rate_des
        footholds[:, 0] += min(max(dx, -limit), limit)
        footholds[:, 1] += min(max(dy, -limit), limit)
        footholds[:, 2] = cfg.foothold_height_m
        return footholds

    def _turn(self, yaw_rate_des: float) -> np.ndarray:
        """Transposed rotation about z that turns the pattern with the body during stance; cached per rate."""
        if yaw_rate_des != self._turn_rate:
            angle = yaw_rate_des * self.stance_time / 2
            c, s = math.cos(angle), math.sin(angle)
            self._turn_matrix = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
            self._turn_rate = yaw_rate_des
        return self._turn_matrix


@dataclass(frozen=True, slots=True)
class SwingShape:
    """The parts of a swing path that depend only on swing progress, per leg, so they can be tabulated."""

    blend: tuple[float, ...]  # smooth step of progress, for x and y
    blend_rate: tuple[float, ...]  # its derivative
    rising: tuple[bool, ...]  # first half of swing (z goes up to the apex)
    blend_z: tuple[float, ...]  # smooth step of the half-swing progress, for z
    blend_z_rate: tuple[float, ...]  # its derivative


def swing_shape(progress: np.ndarray) -> SwingShape:
    """Swing shape at swing progress (4,) in [0, 1]."""
    s = np.clip(progress, 0.0, 1.0)
    b, db, _ = smooth_step(s)
    rising = s < 0.5
    bz, dbz, _ = smooth_step(np.where(rising, 2 * s, 2 * s - 1))
    return SwingShape(*(tuple(values.tolist()) for values in (b, db, rising, bz, dbz)))


def swing_path(start: np.ndarray, end: np.ndarray, shape: SwingShape, swing_time_s: float,
               height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """World position and velocity (4, 3) of each swing foot from start to end with a given shape."""
    positions, velocities = [], []
    legs = zip(start.tolist(), end.tolist(), shape.blend, shape.blend_rate, shape.rising, shape.blend_z,
               shape.blend_z_rate)
    for (x0, y0, z0), (x1, y1, z1), b, db, rising, bz, dbz in legs:  # plain floats: 4 legs of 3 axes
        dx, dy = x1 - x0, y1 - y0
        z_apex = z0 + height_m
        z_from, z_to = (z0, z_apex) if rising else (z_apex, z1)
        z_rise = z_to - z_from
        positions.append([x0 + b * dx, y0 + b * dy, z_from + bz * z_rise])
        velocities.append([db * dx / swing_time_s, db * dy / swing_time_s, dbz * z_rise * (2 / swing_time_s)])
    return np.array(positions), np.array(velocities)
