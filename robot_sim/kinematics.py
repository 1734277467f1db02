"""Analytic leg kinematics of the Mini Cheetah, vectorised over the four legs.

The controller side uses these (from encoder angles) and never asks MuJoCo for Jacobians, as on
the robot. Frames: the leg ("hip") frame has the body's orientation and its origin at the ab/ad
pivot; joint angles are zero with the leg straight down, positive hip/knee angles move the foot
towards +x (Mini Cheetah convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.constants import FRONT_SIGN, NUM_LEGS, SIDE_SIGN

_SIDE_SIGNS = SIDE_SIGN.tolist()


@dataclass(frozen=True)
class LegGeometry:
    """Link lengths (m) and ab/ad pivot placement of one Mini Cheetah leg."""

    abad_x_m: float = 0.19
    abad_y_m: float = 0.049
    abad_link_m: float = 0.062
    thigh_m: float = 0.209
    shank_m: float = 0.195
    knee_y_offset_m: float = 0.004

    def hip_positions(self) -> np.ndarray:
        """(4, 3) ab/ad pivot positions in the body frame, relative to the trunk CoM."""
        return np.stack(
            [FRONT_SIGN * self.abad_x_m, SIDE_SIGN * self.abad_y_m, np.zeros(NUM_LEGS)], axis=1
        )


def foot_position_and_jacobian(geometry: LegGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot positions (4, 3) in the leg frames and Jacobians (4, 3, 3) from joint angles q (4, 3)."""
    lateral = geometry.abad_link_m + geometry.knee_y_offset_m
    l2, l3 = geometry.thigh_m, geometry.shank_m
    angles = q.copy()
    angles[:, 2] += q[:, 1]  # columns: abad, hip, hip + knee
    positions, jacobians = [], []
    # Plain float math per leg: a dozen numpy calls on (4,) columns cost more than the arithmetic.
    for side, (s1, s2, s23), (c1, c2, c23) in zip(_SIDE_SIGNS, np.sin(angles).tolist(), np.cos(angles).tolist()):
        l1 = lateral * side
        reach = l3 * c23 + l2 * c2  # leg length projected into its sagittal plane
        forward = l3 * s23 + l2 * s2
        y = l1 * c1 + reach * s1
        z = l1 * s1 - reach * c1
        positions.append([forward, y, z])
        jacobians.append([[0.0, reach, l3 * c23], [-z, -forward * s1, -l3 * s23 * s1], [y, forward * c1, l3 * s23 * c1]])
    return np.array(positions), np.array(jacobians)


def inverse_kinematics(geometry: LegGeometry, position: np.ndarray) -> np.ndarray:
    """Joint angles (4, 3) placing each foot at ``position`` (4, 3) in its leg frame, knee bent forward."""
    l1 = (geometry.abad_link_m + geometry.knee_y_offset_m) * SIDE_SIGN
    l2, l3 = geometry.thigh_m, geometry.shank_m
    x, y, z = position[:, 0], position[:, 1], position[:, 2]
    reach = np.sqrt(np.maximum(y**2 + z**2 - l1**2, 1e-9))
    q_abad = np.arctan2(z * l1 + y * reach, y * l1 - z * reach)
    cos_knee = np.clip((x**2 + reach**2 - l2**2 - l3**2) / (2 * l2 * l3), -1.0, 1.0)
    q_knee = np.arccos(cos_knee)
    q_hip = np.arctan2(x, reach) - np.arctan2(l3 * np.sin(q_knee), l2 + l3 * np.cos(q_knee))
    return np.stack([q_abad, q_hip, q_knee], axis=1)


def shank_angular_velocity(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """(4, 3) angular velocity of each shank relative to the trunk, in the body frame.

    Ab/ad turns about body +x; hip and knee turn about -y of the ab/ad frame, which is the body
    y axis rotated by the ab/ad angle about x.
    """
    rates = []
    for (abad, _, _), (abad_rate, hip_rate, knee_rate) in zip(q.tolist(), qd.tolist()):
        sagittal_rate = hip_rate + knee_rate
        rates.append([abad_rate, -sagittal_rate * math.cos(abad), -sagittal_rate * math.sin(abad)])
    return np.array(rates)


def contact_point(foot_rel_body: np.ndarray, foot_vel_rel_body: np.ndarray, shank_rate: np.ndarray,
                  down_body: np.ndarray, foot_radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (4, 3), relative to the trunk in the body frame, of each foot's lowest point.

    On a foot sphere rolling without slip this material point is at rest on the ground, while the
    sphere's centre moves by (shank rate x radius): using it removes a rolling bias of about
    r v / L (0.04 to 0.07 m/s at 1 m/s) from the leg-odometry velocity. ``down_body`` is world -z
    expressed in the body frame.
    """
    ox, oy, oz = (foot_radius_m * np.asarray(down_body)).tolist()
    velocities = [  # foot velocity + shank_rate x offset, written out: np.cross is slow on small arrays
        [(wy * oz - wz * oy) + vx, (wz * ox - wx * oz) + vy, (wx * oy - wy * ox) + vz]
        for (wx, wy, wz), (vx, vy, vz) in zip(np.asarray(shank_rate).tolist(), np.asarray(foot_vel_rel_body).tolist())
    ]
    return foot_rel_body + (ox, oy, oz), np.array(velocities)
