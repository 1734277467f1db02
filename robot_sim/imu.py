"""The simulated IMU's model: noise bounds, quaternion helpers, and the frame its attitude is relative to."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImuConfig:
    """IMU noise, uniform in +-bound as in the Mini Cheetah simulator, and the frame of its attitude."""

    accel_noise_mps2: float = 0.005
    gyro_noise_rps: float = 0.005
    orientation_noise_rad: float = 0.003  # bound of a random rotation vector applied to the quaternion
    encoder_angle_noise_rad: float = 0.0
    encoder_speed_noise_rps: float = 0.0
    # What the IMU's attitude is relative to, as a time constant (s) with which its "down" follows the
    # true gravity direction. inf (default): never; the attitude is relative to the simulator's world
    # frame, as the Mini Cheetah simulator's IMU has it (and the paper's Figure 4 gravity sway with it).
    # A finite value models a real AHRS (the robot's MicroStrain passes its own gravity-referenced
    # quaternion through), whose accelerometer tilt correction aligns its down with gravity: under a
    # tilted gravity (a slope proxy) the attitude, the accelerometer and the leg kinematics then agree,
    # as on a real slope. 0 follows at once.
    attitude_reference_s: float = float("inf")

    def __post_init__(self) -> None:
        if not self.attitude_reference_s >= 0.0:
            raise ValueError(f"imu.attitude_reference_s must be >= 0 s (inf: the simulator's world frame), "
                             f"got {self.attitude_reference_s}")


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a.tolist()
    bw, bx, by, bz = b.tolist()
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


class GravityReference:
    """The IMU attitude's reference frame: world, or a "down" that follows the gravity direction (an AHRS).

    Rotates the IMU quaternion in MjData's sensor buffer after each physics step, so the numpy and the
    compiled estimator read the same sample. Inactive (nothing touched) until gravity leaves the world's
    -z or with an infinite time constant.
    """

    def __init__(self, time_constant_s: float, dt: float):
        self.follow = math.isfinite(time_constant_s)
        self.rate = 1.0 if time_constant_s == 0.0 else dt / (time_constant_s + dt)  # first-order, per step
        self.down = np.array([0.0, 0.0, -1.0])  # the AHRS's down, world frame
        self.goal = self.down.copy()
        self.active = False

    def target(self, gravity_mps2: np.ndarray) -> None:
        """The gravity the reference now converges to."""
        norm = float(np.linalg.norm(gravity_mps2))
        if self.follow and norm > 0.0:
            self.goal = np.asarray(gravity_mps2, dtype=float) / norm
            self.active = self.active or not np.array_equal(self.goal, self.down)

    def step(self, sensordata: np.ndarray, quat_slice: slice) -> None:
        """Move the reference one physics step toward gravity; rotate the IMU quaternion into it."""
        down = self.down + self.rate * (self.goal - self.down)
        self.down = down / np.linalg.norm(down)
        sensordata[quat_slice] = quat_multiply(alignment(self.down), sensordata[quat_slice])


def alignment(down: np.ndarray) -> np.ndarray:
    """The smallest rotation (w, x, y, z) taking the unit vector ``down`` (world) to -z."""
    target = np.array([0.0, 0.0, -1.0])
    quat = np.concatenate(([1.0 + float(down @ target)], np.cross(down, target)))
    return quat / np.linalg.norm(quat)


def small_rotation(rotation_vector: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation vector."""
    x, y, z = rotation_vector.tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    scale = math.sin(angle / 2) / angle
    return np.array([math.cos(angle / 2), scale * x, scale * y, scale * z])
