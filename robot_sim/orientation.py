"""IMU orientation as on the Mini Cheetah: the IMU's quaternion passed through, initial yaw removed.

Frames: `R_wb` maps body vectors to world vectors (v_world = R_wb @ v_body); quaternions are
(w, x, y, z); roll, pitch, yaw are ZYX Euler angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.checked_inputs import InputBuffer
from robot_sim.constants import GRAVITY_MPS2

GRAVITY_WORLD_MPS2 = np.array([0.0, 0.0, GRAVITY_MPS2])


@dataclass(frozen=True)
class OrientationEstimate:
    """Orientation and IMU rates of one sample, initial yaw removed (fields as in StateEstimate)."""

    R_wb: np.ndarray
    rpy: np.ndarray
    quat_wxyz: np.ndarray
    omega_body: np.ndarray
    omega_world: np.ndarray
    accel_world: np.ndarray


def _rotation_rows(w: float, x: float, y: float, z: float) -> list[list[float]]:
    """Rows of the body-to-world rotation of a (not necessarily unit) quaternion."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return [
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ]


def _rpy_of_rows(rows: list[list[float]]) -> list[float]:
    """ZYX roll, pitch, yaw of rotation rows R = Rz(yaw) Ry(pitch) Rx(roll)."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = rows
    return [math.atan2(r21, r22), math.asin(max(-1.0, min(1.0, -r20))), math.atan2(r10, r00)]


def quat_to_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix of a (not necessarily unit) quaternion (w, x, y, z)."""
    return np.array(_rotation_rows(*np.asarray(quat_wxyz, dtype=float).tolist()))


def rotation_to_rpy(R_wb: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of R_wb = Rz(yaw) Ry(pitch) Rx(roll)."""
    return np.array(_rpy_of_rows(np.asarray(R_wb, dtype=float).tolist()))


class OrientationEstimator:
    """IMU pass-through as on the Mini Cheetah: no filtering; the first sample's yaw is removed."""

    def __init__(self) -> None:
        self._inputs = InputBuffer({"quat_wxyz": (4,), "gyro": (3,), "accel": (3,)})
        self._initial_half_yaw: tuple[float, float] | None = None  # cos, sin of yaw0 / 2

    def reset(self) -> None:
        """Forget the initial yaw; the next sample defines heading zero again."""
        self._initial_half_yaw = None

    def update(self, quat_wxyz: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> OrientationEstimate:
        """Orientation from the IMU quaternion, gyro (rad/s, body) and specific force (m/s^2, body)."""
        return OrientationEstimate(*self.step_checked(*self._inputs.load((quat_wxyz, gyro, accel))))

    def step_checked(self, quat_wxyz: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, ...]:
        """OrientationEstimate fields from inputs already checked for shape and finiteness."""
        w, x, y, z = quat_wxyz.tolist()
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm == 0.0:
            raise ValueError("quat_wxyz has zero norm")
        if self._initial_half_yaw is None:
            half_yaw = 0.5 * math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
            self._initial_half_yaw = (math.cos(half_yaw), math.sin(half_yaw))
        c, s = self._initial_half_yaw  # q(yaw0) = (c, 0, 0, s); orientation = q(yaw0)^-1 (x) q
        quat = [(c * w + s * z) / norm, (c * x + s * y) / norm, (c * y - s * x) / norm,
                (c * z - s * w) / norm]
        rows = _rotation_rows(*quat)
        R_wb = np.array(rows)
        accel_world = R_wb.dot(accel)
        accel_world -= GRAVITY_WORLD_MPS2
        return R_wb, np.array(_rpy_of_rows(rows)), np.array(quat), gyro.copy(), R_wb.dot(gyro), accel_world
