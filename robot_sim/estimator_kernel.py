"""Compiled twin of the on-board estimator tick: IMU noise, leg kinematics, orientation and the linear KF.

The same arithmetic as `plant.read_sensors`, `kinematics.foot_position_and_jacobian`,
`kinematics.contact_point`, `orientation.OrientationEstimator` and `estimator.LinearKFEstimator`,
written as loops that numba compiles, so one call replaces some forty numpy calls. The numpy
classes stay the reference: `tests/test_compiled_tick.py` compares the two on the same inputs. The KF
works on the reference filter's own arrays (state X and the prior input holding P), so either
implementation can take over from the other at any tick.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robot_sim.constants import GRAVITY_MPS2
from robot_sim.estimator import (BLOCK_ROWS, BLOCK_STATES, COVARIANCE_SIZE,
                                 HORIZONTAL_DET_LIMIT_M4, HORIZONTAL_SHRINK_FACTOR, LinearKFEstimator, StateEstimate)
from robot_sim.kinematics import LegGeometry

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
def _trust(phase, window):
    """Contact trust of one foot (estimator._trust)."""
    ramp = (phase if phase < 0.5 else 1.0 - phase) / window
    return 0.0 if ramp < 0.0 else ramp if ramp < 1.0 else 1.0


@njit(cache=True)
def _cholesky_solve(S, B, out):
    """out = S^-1 B for a symmetric positive definite S (n, n) and B (n, m), by Cholesky."""
    n, m = B.shape
    L = np.zeros((n, n))
    for j in range(n):
        total = S[j, j]
        for k in range(j):
            total -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(total)
        for i in range(j + 1, n):
            total = S[i, j]
            for k in range(j):
                total -= L[i, k] * L[j, k]
            L[i, j] = total / L[j, j]
    for col in range(m):
        for i in range(n):
            total = B[i, col]
            for k in range(i):
                total -= L[i, k] * out[k, col]
            out[i, col] = total / L[i, i]
        for i in range(n - 1, -1, -1):
            total = out[i, col]
            for k in range(i + 1, n):
                total -= L[k, i] * out[k, col]
            out[i, col] = total / L[i, i]


@njit(cache=True)
def _prior(P_flat, suspicion, fused_variance, vertical, params, P_prior, CP, S):
    """P^- = A sym(P) A^T + Q, C P^- and S = C P^- C^T + R of one axis block (the reference tabulates these).

    params[7:] = [body position noise, body velocity noise, foot process noise per step,
    offset sensor noise, foot height sensor noise, padding variance].
    """
    dt = params[0]
    q_position, q_velocity, q_foot = params[7], params[8], params[9]
    r_offset, r_height, padding = params[10], params[11], params[12]
    n = BLOCK_STATES
    for i in range(n):
        for j in range(n):
            P_prior[i, j] = 0.5 * (P_flat[i * n + j] + P_flat[j * n + i])
    for j in range(n):  # A P: row 0 += dt row 1
        P_prior[0, j] += dt * P_prior[1, j]
    for i in range(n):  # (A P) A^T: column 0 += dt column 1
        P_prior[i, 0] += dt * P_prior[i, 1]
    P_prior[0, 0] += q_position
    P_prior[1, 1] += q_velocity
    for leg in range(NUM_LEGS):
        P_prior[2 + leg, 2 + leg] += q_foot * suspicion[leg]
    for j in range(n):  # rows of C: offsets p - p_foot, fused velocity, foot heights (vertical block only)
        for leg in range(NUM_LEGS):
            CP[leg, j] = P_prior[0, j] - P_prior[2 + leg, j]
            CP[NUM_LEGS + 1 + leg, j] = P_prior[2 + leg, j] if vertical else 0.0
        CP[NUM_LEGS, j] = P_prior[1, j]
    for a in range(BLOCK_ROWS):
        for leg in range(NUM_LEGS):
            S[a, leg] = CP[a, 0] - CP[a, 2 + leg]
            S[a, NUM_LEGS + 1 + leg] = CP[a, 2 + leg] if vertical else 0.0
        S[a, NUM_LEGS] = CP[a, 1]
    for leg in range(NUM_LEGS):
        S[leg, leg] += r_offset
        S[NUM_LEGS + 1 + leg, NUM_LEGS + 1 + leg] += r_height * suspicion[leg] if vertical else padding
    S[NUM_LEGS, NUM_LEGS] += fused_variance


@njit(cache=True)
def _slip_gates(X, R, omega_body, accel_world, contact, phase, window, dt, start, full, gates):
    """Per-foot trust factor from the foot's horizontal world speed above the stillest stance foot's
    (LinearKFEstimator._slip_gates)."""
    vx, vy = X[0, 1] + dt * accel_world[0], X[1, 1] + dt * accel_world[1]
    wx, wy, wz = omega_body[0], omega_body[1], omega_body[2]
    speeds = np.empty(NUM_LEGS)
    stillest = np.inf
    for leg in range(NUM_LEGS):
        px, py, pz = contact[leg, 0], contact[leg, 1], contact[leg, 2]
        fx = wy * pz - wz * py + contact[leg, 3]
        fy = wz * px - wx * pz + contact[leg, 4]
        fz = wx * py - wy * px + contact[leg, 5]
        ux = vx + R[0, 0] * fx + R[0, 1] * fy + R[0, 2] * fz
        uy = vy + R[1, 0] * fx + R[1, 1] * fy + R[1, 2] * fz
        speeds[leg] = math.sqrt(ux * ux + uy * uy)
        if _trust(phase[leg], window) > 0.0 and speeds[leg] < stillest:
            stillest = speeds[leg]
    if stillest == np.inf:
        stillest = 0.0
    for leg in range(NUM_LEGS):
        excess = speeds[leg] - stillest
        if full > start:
            gates[leg] = min(1.0, max(0.0, (full - excess) / (full - start)))
        else:
            gates[leg] = 1.0 if excess < start else 0.0


@njit(cache=True)
def kf_update(X, prior_input, R, omega_body, accel_world, contact, phase, params):
    """One predict/correct step of the linear KF on the reference filter's arrays (LinearKFEstimator.step_checked).

    X (4, 6) rows x, y, z, 0; prior_input (2, 42) = [vec P, noise scales, 1] per block; contact (4, 6)
    foot positions and velocities relative to the trunk; params = [dt, trust window, high suspect
    number, foot velocity sensor noise, slip gate start and full speeds (m/s, inf: off), unused, then the
    noise values `_prior` reads].
    """
    dt, window, suspect, velocity_noise = params[0], params[1], params[2], params[3]
    trust, suspicion = np.empty(NUM_LEGS), np.empty(NUM_LEGS)
    gates = np.ones(NUM_LEGS)
    if params[4] != np.inf:
        _slip_gates(X, R, omega_body, accel_world, contact, phase, window, dt, params[4], params[5], gates)
    information = 0.0
    for leg in range(NUM_LEGS):
        trust[leg] = _trust(phase[leg], window) * gates[leg]
        suspicion[leg] = 1.0 + suspect * (1.0 - trust[leg])
        information += 1.0 / suspicion[leg]
    fused_variance = velocity_noise / information
    for block in range(2):
        for leg in range(NUM_LEGS):
            prior_input[block, COVARIANCE_SIZE + leg] = suspicion[leg]
        prior_input[block, COVARIANCE_SIZE + NUM_LEGS] = fused_variance
    P_priors = np.empty((2, BLOCK_STATES, BLOCK_STATES))
    CPs = np.empty((2, BLOCK_ROWS, BLOCK_STATES))
    Ss = np.empty((2, BLOCK_ROWS, BLOCK_ROWS))
    for block in range(2):
        _prior(prior_input[block, :COVARIANCE_SIZE], suspicion, fused_variance, block == 1, params,
               P_priors[block], CPs[block], Ss[block])
    for axis in range(3):  # predict: p += dt v, v += dt a
        X[axis, 0] += dt * X[axis, 1]
        X[axis, 1] += dt * accel_world[axis]
    innovation = np.zeros((4, BLOCK_ROWS))
    weights = np.empty(NUM_LEGS)
    weight_sum = 0.0
    for leg in range(NUM_LEGS):
        weights[leg] = trust[leg] / (suspicion[leg] * information)
        weight_sum += weights[leg]
    offsets = np.empty((3, NUM_LEGS))
    for axis in range(3):
        for leg in range(NUM_LEGS):
            offsets[axis, leg] = R[axis, 0] * contact[leg, 0] + R[axis, 1] * contact[leg, 1] + R[axis, 2] * contact[leg, 2]
            innovation[axis, leg] = (X[axis, 2 + leg] - X[axis, 0]) - offsets[axis, leg]
    qv, uv = np.zeros(3), np.zeros(3)
    for leg in range(NUM_LEGS):
        for axis in range(3):
            qv[axis] += weights[leg] * contact[leg, axis]
            uv[axis] += weights[leg] * contact[leg, 3 + axis]
    wx, wy, wz = omega_body[0], omega_body[1], omega_body[2]
    lx = wy * qv[2] - wz * qv[1] + uv[0]
    ly = wz * qv[0] - wx * qv[2] + uv[1]
    lz = wx * qv[1] - wy * qv[0] + uv[2]
    for axis in range(3):
        innovation[axis, NUM_LEGS] = -(R[axis, 0] * lx + R[axis, 1] * ly + R[axis, 2] * lz) - weight_sum * X[axis, 1]
    for leg in range(NUM_LEGS):
        innovation[2, NUM_LEGS + 1 + leg] = (1.0 - trust[leg]) * (X[2, 0] + offsets[2, leg]) - X[2, 2 + leg]
    gain_T = np.empty((BLOCK_ROWS, BLOCK_STATES))
    for block in range(2):
        P_prior, CP = P_priors[block], CPs[block]
        _cholesky_solve(Ss[block], CP, gain_T)
        for row in (2 * block, 2 * block + 1):
            for state in range(BLOCK_STATES):
                correction = 0.0
                for k in range(BLOCK_ROWS):
                    correction += innovation[row, k] * gain_T[k, state]
                X[row, state] += correction
        for i in range(BLOCK_STATES):
            for j in range(BLOCK_STATES):
                reduction = 0.0
                for k in range(BLOCK_ROWS):
                    reduction += gain_T[k, i] * CP[k, j]
                prior_input[block, i * BLOCK_STATES + j] = P_prior[i, j] - reduction
    if prior_input[0, 0] ** 2 > HORIZONTAL_DET_LIMIT_M4:  # horizontal block: shrink the position variance
        for k in range(1, BLOCK_STATES):
            prior_input[0, k] = 0.0
            prior_input[0, k * BLOCK_STATES] = 0.0
        prior_input[0, 0] /= HORIZONTAL_SHRINK_FACTOR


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
