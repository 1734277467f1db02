"""State estimator of the Mini Cheetah: IMU orientation (robot_sim/orientation.py) and an 18-state linear KF.

Written from section 3 of the shared Mini Cheetah facts (Cheetah-Software's
`VectorNavOrientationEstimator` and `LinearKFPositionVelocityEstimator`). Frames: `R_wb` maps body
vectors to world vectors (v_world = R_wb @ v_body); the facts' `rBody` is its transpose.
Quaternions are (w, x, y, z); roll, pitch, yaw are ZYX Euler angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.checked_inputs import InputBuffer
from robot_sim.constants import NUM_LEGS
from robot_sim.linear_kf import FEET, POSITION, VELOCITY, EstimatorConfig, LinearKFEstimator
from robot_sim.orientation import OrientationEstimator


@dataclass(frozen=True)
class StateEstimate:
    """Body state at one estimator tick; each vector is in the frame its name gives."""

    position: np.ndarray  # (3,) m, body CoM, world frame
    velocity_world: np.ndarray  # (3,) m/s
    velocity_body: np.ndarray  # (3,) m/s
    rpy: np.ndarray  # (3,) rad, ZYX roll, pitch, yaw
    omega_body: np.ndarray  # (3,) rad/s
    omega_world: np.ndarray  # (3,) rad/s
    quat_wxyz: np.ndarray  # (4,) body-to-world unit quaternion
    R_wb: np.ndarray  # (3, 3) body-to-world rotation
    accel_world: np.ndarray  # (3,) m/s^2, linear acceleration without gravity
    foot_positions_world: np.ndarray  # (4, 3) m, KF foot states in leg order


class StateEstimator:
    """Orientation estimator followed by the linear KF, as run each tick on the Mini Cheetah."""

    def __init__(self, config: EstimatorConfig):
        self.orientation = OrientationEstimator()
        self.kf = LinearKFEstimator(config)
        self._inputs = InputBuffer({
            "imu_quat": (4,), "gyro": (3,), "accel": (3,), "foot_rel_body": (NUM_LEGS, 3),
            "foot_vel_rel_body": (NUM_LEGS, 3), "contact_phase": (NUM_LEGS,),
        })
        self._feet_input = self._inputs.vectors("foot_rel_body", 2 * NUM_LEGS)

    def reset(self, position: np.ndarray) -> None:
        """Restart both estimators; the KF starts at ``position`` (m, world) at rest."""
        self.orientation.reset()
        self.kf.reset(position)

    def update(self, imu_quat: np.ndarray, gyro: np.ndarray, accel: np.ndarray, foot_rel_body: np.ndarray,
               foot_vel_rel_body: np.ndarray, contact_phase: np.ndarray) -> StateEstimate:
        """Estimate from one IMU sample (wxyz, rad/s, m/s^2 specific force) and the leg kinematics."""
        arrays = (imu_quat, gyro, accel, foot_rel_body, foot_vel_rel_body, contact_phase)
        quat, gyro, accel, *_, contact_phase = self._inputs.load(arrays)
        R_wb, rpy, quat, omega_body, omega_world, accel_world = self.orientation.step_checked(quat, gyro, accel)
        self.kf.step_checked(R_wb, omega_body, accel_world, self._feet_input, contact_phase)
        state = self.kf.state_rows()
        velocity = state[VELOCITY]
        return StateEstimate(state[POSITION], velocity, velocity.dot(R_wb), rpy, omega_body, omega_world,
                             quat, R_wb, accel_world, state[FEET])
