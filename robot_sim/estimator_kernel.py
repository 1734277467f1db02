"""Compiled twin of the on-board estimator tick: IMU noise, leg kinematics, orientation and the linear KF.

The same arithmetic as `plant.read_sensors`, `kinematics.foot_position_and_jacobian`,
`kinematics.contact_point`, `orientation.OrientationEstimator` and `linear_kf.LinearKFEstimator`
(the KF step is `kf_kernel.kf_update`), written as loops that numba compiles, so one call replaces some forty numpy calls. The numpy
classes stay the reference: `tests/test_compiled_tick.py` compares the two on the same inputs. The KF
works on the reference filter's own arrays (state X and the prior input holding P), so either
implementation can take over from the other at any tick.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robot_sim.constants import GRAVITY_MPS2
from robot_sim.estimator import StateEstimate
from robot_sim.kf_kernel import kf_update
from robot_sim.kinematics import LegGeometry
from robot_sim.linear_kf import LinearKFEstimator

NUM_LEGS = 4
# Layout of the estimate vector written by `estimator_tick` (all float64).
EST_POSITION, EST_VELOCITY_WORLD, EST_VELOCITY_BODY = slice(0, 3), slice(3, 6), slice(6, 9)
EST_RPY, EST_OMEGA_BODY, EST_OMEGA_WORLD = slice(9, 12), slice(12, 15), slice(15, 18)
EST_QUAT, EST_ACCEL_WORLD, EST_FEET = slice(18, 22), slice(22, 25), slice(25, 37)
EST_R_WB = slice(37, 46)
ESTIMATE_SIZE = 46
# Layout of the leg-kinematics output (4 legs x these columns).
LEG_FOOT, LEG_VELOCITY, LEG_REL_BODY, LEG_JACOBIAN = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 18)
LEG_COLUMNS = 18


@njit(cache=True)
def _rotation(w, x, y, z, out):
    """Body-to-world rotation of a (not necessarily unit) quaternion into out (3, 3)."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    out[0, 0] = 1.0 - s * (y * y + z * z); out[0, 1] = s * (x * y - w * z); out[0, 2] = s * (x * z + w * y)
    out[1, 0] = s * (x * y + w * z); out[1, 1] = 1.0 - s * (x * x + z * z); out[1, 2] = s * (y * z - w * x)
    out[2, 0] = s * (x * z - w * y); out[2, 1] = s * (y * z + w * x); out[2, 2] = 1.0 - s * (x * x + y * y)


@njit(cache=True)
def noisy_imu(sensordata, quat_adr, gyro_adr, accel_adr, noise, bounds, imu):
    """IMU sample with uniform noise (noise in [-1, 1], 9 values) into imu = [quat (4), gyro, accel]."""
    x, y, z = noise[0] * bounds[0], noise[1] * bounds[1], noise[2] * bounds[2]
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        bw, bx, by, bz = 1.0, 0.0, 0.0, 0.0
    else:
        scale = math.sin(angle / 2) / angle
        bw, bx, by, bz = math.cos(angle / 2), scale * x, scale * y, scale * z
    aw, ax, ay, az = sensordata[quat_adr], sensordata[quat_adr + 1], sensordata[quat_adr + 2], sensordata[quat_adr + 3]
    imu[0] = aw * bw - ax * bx - ay * by - az * bz
    imu[1] = aw * bx + ax * bw + ay * bz - az * by
    imu[2] = aw * by - ax * bz + ay * bw + az * bx
    imu[3] = aw * bz + ax * by - ay * bx + az * bw
    for axis in range(3):
        imu[4 + axis] = sensordata[gyro_adr + axis] + noise[3 + axis] * bounds[3 + axis]
        imu[7 + axis] = sensordata[accel_adr + axis] + noise[6 + axis] * bounds[6 + axis]


@njit(cache=True)
def leg_kinematics(q, qd, imu_quat, side, lateral, thigh, shank, hips, foot_radius, legs, contact):
    """Per leg: foot position, velocity, position relative to the CoM (body) and Jacobian into legs (4, 18);
    contact (4, 6): position and velocity of each foot's lowest point relative to the trunk (body frame)."""
    w, x, y, z = imu_quat[0], imu_quat[1], imu_quat[2], imu_quat[3]
    s = 2.0 / (w * w + x * x + y * y + z * z)
    ox = -foot_radius * s * (x * z - w * y)  # radius times world -z in the body frame
    oy = -foot_radius * s * (y * z + w * x)
    oz = -foot_radius * (1.0 - s * (x * x + y * y))
    for leg in range(NUM_LEGS):
        q1, q2, q3 = q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]
        s1, s2, s23 = math.sin(q1), math.sin(q2), math.sin(q2 + q3)
        c1, c2, c23 = math.cos(q1), math.cos(q2), math.cos(q2 + q3)
        l1 = lateral * side[leg]
        reach = shank * c23 + thigh * c2
        forward = shank * s23 + thigh * s2
        py = l1 * c1 + reach * s1
        pz = l1 * s1 - reach * c1
        J = legs[leg, LEG_JACOBIAN]
        J[0] = 0.0; J[1] = reach; J[2] = shank * c23
        J[3] = -pz; J[4] = -forward * s1; J[5] = -shank * s23 * s1
        J[6] = py; J[7] = forward * c1; J[8] = shank * s23 * c1
        legs[leg, 0], legs[leg, 1], legs[leg, 2] = forward, py, pz
        for axis in range(3):
            legs[leg, 3 + axis] = (J[3 * axis] * qd[3 * leg] + J[3 * axis + 1] * qd[3 * leg + 1]
                                   + J[3 * axis + 2] * qd[3 * leg + 2])
            legs[leg, 6 + axis] = hips[leg, axis] + legs[leg, axis]
        sagittal = qd[3 * leg + 1] + qd[3 * leg + 2]
        wx, wy, wz = qd[3 * leg], -sagittal * math.cos(q1), -sagittal * math.sin(q1)
        contact[leg, 0], contact[leg, 1], contact[leg, 2] = legs[leg, 6] + ox, legs[leg, 7] + oy, legs[leg, 8] + oz
        contact[leg, 3] = (wy * oz - wz * oy) + legs[leg, 3]
        contact[leg, 4] = (wz * ox - wx * oz) + legs[leg, 4]
        contact[leg, 5] = (wx * oy - wy * ox) + legs[leg, 5]


@njit(cache=True)
def orientation(imu, half_yaw, estimate, R):
    """IMU orientation with the initial yaw removed: quat, R_wb, rpy, omega and world acceleration into estimate.

    half_yaw = [cos, sin, set]: cos and sin of half the initial yaw, set to 1 once the first sample gave them.
    """
    w, x, y, z = imu[0], imu[1], imu[2], imu[3]
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if half_yaw[2] == 0.0:  # the first sample after a reset defines heading zero
        angle = 0.5 * math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
        half_yaw[0], half_yaw[1], half_yaw[2] = math.cos(angle), math.sin(angle), 1.0
    c, s = half_yaw[0], half_yaw[1]
    qw, qx, qy, qz = (c * w + s * z) / norm, (c * x + s * y) / norm, (c * y - s * x) / norm, (c * z - s * w) / norm
    estimate[18], estimate[19], estimate[20], estimate[21] = qw, qx, qy, qz
    _rotation(qw, qx, qy, qz, R)
    estimate[9] = math.atan2(R[2, 1], R[2, 2])
    estimate[10] = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    estimate[11] = math.atan2(R[1, 0], R[0, 0])
    for axis in range(3):
        estimate[12 + axis] = imu[4 + axis]
        estimate[15 + axis] = R[axis, 0] * imu[4] + R[axis, 1] * imu[5] + R[axis, 2] * imu[6]
        estimate[22 + axis] = R[axis, 0] * imu[7] + R[axis, 1] * imu[8] + R[axis, 2] * imu[9]
    estimate[24] -= GRAVITY_MPS2
    for row in range(3):
        for col in range(3):
            estimate[37 + 3 * row + col] = R[row, col]


@njit(cache=True)
def estimator_tick(sensordata, imu_adr, noise, bounds, q, qd, geometry, hips, half_yaw, X, prior_input, kf_params, phase, imu, legs, contact, estimate):
    """Sense, kinematics, orientation and KF for one control tick; writes imu, legs, contact and estimate.

    geometry = [lateral, thigh, shank, foot radius] with side signs in geometry[4:8]. Returns False
    when a sensor value is not finite (nothing is updated then).
    """
    noisy_imu(sensordata, imu_adr[0], imu_adr[1], imu_adr[2], noise, bounds, imu)
    total = 0.0
    for i in range(10):
        total += imu[i] * imu[i]
    for i in range(q.shape[0]):
        total += q[i] * q[i] + qd[i] * qd[i]
    if not math.isfinite(total):
        return False
    leg_kinematics(q, qd, imu, geometry[4:8], geometry[0], geometry[1], geometry[2], hips, geometry[3], legs, contact)
    R = np.empty((3, 3))
    orientation(imu, half_yaw, estimate, R)
    kf_update(X, prior_input, R, estimate[12:15], estimate[22:25], contact, phase, kf_params)
    for axis in range(3):
        estimate[axis] = X[axis, 0]
        estimate[3 + axis] = X[axis, 1]
        for leg in range(NUM_LEGS):
            estimate[25 + 3 * leg + axis] = X[axis, 2 + leg]
    for axis in range(3):  # velocity in the body frame: R^T v
        estimate[6 + axis] = R[0, axis] * X[0, 1] + R[1, axis] * X[1, 1] + R[2, axis] * X[2, 1]
    return True


class CompiledEstimator:
    """The estimator tick (IMU noise, kinematics, orientation, KF) as one compiled call on the reference KF's arrays."""

    def __init__(self, kf: LinearKFEstimator, geometry: LegGeometry, hip_positions: np.ndarray, foot_radius_m: float):
        self.kf = kf
        self._X, self._prior_input = kf.compiled_arrays()
        config = kf.config
        side = [-1.0, 1.0, -1.0, 1.0]
        self._geometry = np.array([geometry.abad_link_m + geometry.knee_y_offset_m, geometry.thigh_m,
                                   geometry.shank_m, foot_radius_m, *side])
        self._hips = np.ascontiguousarray(hip_positions, dtype=float)
        dt = config.dt_s
        self._kf_params = np.array([
            dt, config.trust_window, config.high_suspect_number, config.foot_sensor_noise_velocity,
            config.slip_gate_start_mps, config.slip_gate_full_mps, 0.0,
            dt / 20.0 * config.imu_process_noise_position, dt * 9.8 / 20.0 * config.imu_process_noise_velocity,
            dt * config.foot_process_noise_position, config.foot_sensor_noise_position,
            config.foot_height_sensor_noise, kf.PADDING_VARIANCE])
        self._half_yaw = np.zeros(3)
        self.imu = np.empty(10)
        self.legs = np.empty((NUM_LEGS, LEG_COLUMNS))
        self.contact = np.empty((NUM_LEGS, 6))
        self._estimate = np.empty(ESTIMATE_SIZE)

    def reset(self) -> None:
        """Forget the initial yaw (the KF is reset through the reference filter)."""
        self._half_yaw[:] = 0.0

    def update(self, sensordata: np.ndarray, imu_addresses: np.ndarray, noise: np.ndarray, noise_bounds: np.ndarray,
               q: np.ndarray, qd: np.ndarray, phase: np.ndarray) -> StateEstimate:
        """Estimate from the raw sensor buffer, the IMU noise draw (9 in [-1, 1]) and the encoders (12,)."""
        try:
            ok = estimator_tick(sensordata, imu_addresses, noise, noise_bounds, q, qd, self._geometry, self._hips,
                                self._half_yaw, self._X, self._prior_input, self._kf_params, phase, self.imu,
                                self.legs, self.contact, self._estimate)
        except ZeroDivisionError as error:  # a zero-norm quaternion, as the reference's ValueError says
            raise ValueError(f"IMU quaternion has zero norm: {self.imu[:4].tolist()}") from error
        if not ok:
            raise ValueError(f"IMU or encoder reading is not finite: imu {self.imu.tolist()}, q {q.tolist()}, "
                             f"qd {qd.tolist()}; the estimator keeps its last state")
        return estimate_from_vector(self._estimate)


def estimate_from_vector(estimate: np.ndarray) -> StateEstimate:
    """The StateEstimate of an estimate vector (ESTIMATE_SIZE,) written by `estimator_tick` (copied)."""
    e = estimate.copy()
    return StateEstimate(e[EST_POSITION], e[EST_VELOCITY_WORLD], e[EST_VELOCITY_BODY], e[EST_RPY], e[EST_OMEGA_BODY],
                         e[EST_OMEGA_WORLD], e[EST_QUAT], e[EST_R_WB].reshape(3, 3), e[EST_ACCEL_WORLD],
                         e[EST_FEET].reshape(NUM_LEGS, 3))
