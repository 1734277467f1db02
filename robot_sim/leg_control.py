"""Leg commands and the leg controller: Cartesian impedance plus force feed-forward through J^T.

As on the Mini Cheetah's LegController: tau = J^T [f_ff + Kp_c (p_des - p) + Kd_c (v_des - v)]
+ Kp_j (q_des - q) + Kd_j (qd_des - qd) + tau_ff, all in the leg frames, run at 500 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.constants import NUM_LEGS


@dataclass
class LegCommand:
    """Per-leg command (4, 3) arrays; gains are diagonals. Forces are what the foot applies."""

    force_ff: np.ndarray
    p_des: np.ndarray
    v_des: np.ndarray
    kp_cartesian: np.ndarray
    kd_cartesian: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    kp_joint: np.ndarray
    kd_joint: np.ndarray

    @classmethod
    def zeros(cls) -> "LegCommand":
        """A command that asks for nothing."""
        return cls(*(np.zeros((NUM_LEGS, 3)) for _ in range(9)))


def leg_torques(command: LegCommand, q: np.ndarray, qd: np.ndarray, foot_position: np.ndarray,
                foot_velocity: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """Desired joint torques (4, 3) from a leg command and the measured leg state."""
    force = (command.force_ff + command.kp_cartesian * (command.p_des - foot_position)
             + command.kd_cartesian * (command.v_des - foot_velocity))
    torque = np.matmul(force[:, None, :], jacobian)[:, 0, :]
    torque += command.kp_joint * (command.q_des - q) + command.kd_joint * (command.qd_des - qd)
    return torque
