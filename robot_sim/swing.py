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

    def plan(self, position: np.ndarray, velocity_world: np.ndarray, R_wb: np.ndarray, v_des_body: np.ndarray,
             yaw_rate_des: float, swing_remaining_s: np.ndarray) -> np.ndarray:
        """(4, 3) world-frame footholds."""
        cfg = self.config
        vx_des, vy_des = float(v_des_body[0]), float(v_des_body[1])
        angle = yaw_rate_des * self.stance_time / 2  # turn the pattern with the body during stance
        c, s = math.cos(angle), math.sin(angle)
        turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # transposed rotation about z
        body = (self.nominal + abs(vx_des) * self.interleave) @ turn
        body += np.outer(swing_remaining_s, (vx_des, vy_des, 0.0))
        footholds = body @ R_wb.T
        footholds += position
        vx_des_world = R_wb[0, 0] * vx_des + R_wb[0, 1] * vy_des
        vy_des_world = R_wb[1, 0] * vx_des + R_wb[1, 1] * vy_des
        vx, vy = float(velocity_world[0]), float(velocity_world[1])
        centrifugal = 0.5 * float(position[2]) / GRAVITY_MPS2
        gain, limit = cfg.velocity_feedback_gain_s, cfg.max_offset_m
        dx = vx * 0.5 * self.stance_time + gain * (vx - vx_des_world) + centrifugal * vy * yaw_rate_des
        dy = vy * 0.5 * self.stance_time + gain * (vy - vy_des_world) - centrifugal * vx * yaw_rate_des
        footholds[:, 0] += min(max(dx, -limit), limit)
        footholds[:, 1] += min(max(dy, -limit), limit)
        footholds[:, 2] = cfg.foothold_height_m
        return footholds


def swing_reference(start: np.ndarray, end: np.ndarray, progress: np.ndarray, swing_time_s: float,
                    height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """World position and velocity (4, 3) of each swing foot at swing progress in [0, 1]."""
    s = np.clip(progress, 0.0, 1.0)[:, None]
    b, db, _ = smooth_step(s)
    delta = end - start
    position = start + b * delta
    velocity = db * delta / swing_time_s
    rising = s[:, 0] < 0.5
    half = np.where(rising, 2 * s[:, 0], 2 * s[:, 0] - 1)
    bz, dbz, _ = smooth_step(half)
    z_apex = start[:, 2] + height_m
    z_from = np.where(rising, start[:, 2], z_apex)
    z_to = np.where(rising, z_apex, end[:, 2])
    position[:, 2] = z_from + bz * (z_to - z_from)
    velocity[:, 2] = dbz * (z_to - z_from) * (2 / swing_time_s)
    return position, velocity
