"""Contract tests of the state estimator: trust law, orientation, KF convergence and equivalence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_sim.constants import GRAVITY_MPS2, NUM_LEGS
from robot_sim.estimator import StateEstimator
from robot_sim.linear_kf import EstimatorConfig, LinearKFEstimator, contact_trust
from robot_sim.orientation import OrientationEstimator, quat_to_rotation, rotation_to_rpy
from common.typed_config import from_mapping

DT_S = 0.002
# Foot positions relative to the body CoM (m, body frame) near the stand pose, leg order FR, FL, HR, HL.
STAND_FEET_BODY = np.array([[0.19, -0.11, -0.29], [0.19, 0.11, -0.29],
                            [-0.19, -0.11, -0.29], [-0.19, 0.11, -0.29]])


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) from elementary rotations."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(w, x, y, z) of Rz(yaw) Ry(pitch) Rx(roll), as the product of three axis quaternions."""
    def multiply(a, b):
        w1, x1, y1, z1 = a
        w2, x2, y2, z2 = b
        return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    qy = np.array([math.cos(pitch / 2), 0, math.sin(pitch / 2), 0])
    qz = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    return multiply(qz, multiply(qy, qx))


def test_trust_law_at_published_phases():
    trust = contact_trust(np.array([0.0, 0.1, 0.5, 0.9, 1.0]), trust_window=0.2)
    np.testing.assert_allclose(trust, [0.0, 0.5, 1.0, 0.5, 0.0], atol=1e-12)


def test_rotation_to_rpy_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(50):
        rpy = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        R = rotation_from_rpy(*rpy)
        np.testing.assert_allclose(rotation_to_rpy(R), rpy, atol=1e-9)
        np.testing.assert_allclose(quat_to_rotation(quat_from_rpy(*rpy)), R, atol=1e-12)


def at_rest(roll: float, pitch: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """IMU quaternion and accelerometer specific force (+g up, body frame) of a body at rest."""
    return quat_from_rpy(roll, pitch, yaw), rotation_from_rpy(roll, pitch, yaw).T @ [0.0, 0.0, GRAVITY_MPS2]


def test_orientation_removes_initial_yaw_and_gravity():
    estimator = OrientationEstimator()
    quat, force = at_rest(0.1, -0.2, 0.7)
    first = estimator.update(quat, np.zeros(3), force)
    np.testing.assert_allclose(first.rpy, [0.1, -0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(first.accel_world, np.zeros(3), atol=1e-12)
    gyro = np.array([0.3, -0.1, 0.2])
    quat, force = at_rest(0.1, -0.2, 0.9)
    second = estimator.update(quat, gyro, force)
    np.testing.assert_allclose(second.rpy, [0.1, -0.2, 0.2], atol=1e-12)
    np.testing.assert_allclose(second.R_wb, rotation_from_rpy(0.1, -0.2, 0.2), atol=1e-12)
    np.testing.assert_allclose(second.omega_world, second.R_wb @ gyro, atol=1e-12)
    np.testing.assert_allclose(second.accel_world, np.zeros(3), atol=1e-12)
    estimator.reset()
    np.testing.assert_allclose(estimator.update(quat_from_rpy(0, 0, 0.9), gyro, np.zeros(3)).rpy, 0.0, atol=1e-12)


def stance_inputs(R_wb, omega_body, body_position, body_velocity, feet_world, rng, noise=1.0):
    """Exact leg kinematics of feet fixed on the ground, plus small noise: p_rel and its rate."""
    foot_rel = (feet_world - body_position) @ R_wb
    foot_vel = -np.cross(omega_body, foot_rel) - R_wb.T @ body_velocity
    return (foot_rel + noise * rng.normal(0.0, 1e-3, (NUM_LEGS, 3)),
            foot_vel + noise * rng.normal(0.0, 1e-2, (NUM_LEGS, 3)))


def test_kf_velocity_converges_to_truth_on_constant_velocity_walk():
    rng = np.random.default_rng(2)
    roll, pitch, yaw0, yaw_rate = 0.05, -0.03, 0.4, 0.3
    v_true, p0 = np.array([0.5, 0.1, 0.0]), np.array([0.0, 0.0, 0.29])
    feet_world = p0 + STAND_FEET_BODY @ rotation_from_rpy(roll, pitch, yaw0).T
    feet_world[:, 2] = 0.0
    estimator = StateEstimator(EstimatorConfig(dt_s=DT_S))
    estimator.reset(p0)
    for tick in range(1000):
        t = (tick + 1) * DT_S
        R_true = rotation_from_rpy(roll, pitch, yaw0 + yaw_rate * t)
        omega_body = R_true.T @ np.array([0.0, 0.0, yaw_rate])
        quat, specific_force = at_rest(roll, pitch, yaw0 + yaw_rate * t)  # constant velocity: no acceleration
        foot_rel, foot_vel = stance_inputs(R_true, omega_body, p0 + v_true * t, v_true, feet_world, rng)
        gyro, accel = omega_body + rng.normal(0, 0.005, 3), specific_force + rng.normal(0, 0.05, 3)
        estimate = estimator.update(quat, gyro, accel, foot_rel, foot_vel, np.full(NUM_LEGS, 0.5))
    # The estimator's world frame has the initial yaw removed.
    np.testing.assert_allclose(estimate.velocity_world, rotation_from_rpy(0, 0, -yaw0) @ v_true, atol=0.01)
    np.testing.assert_allclose(estimate.velocity_body, R_true.T @ v_true, atol=0.01)
    assert abs(estimate.position[2] - p0[2]) < 0.01


def run_with_corrupted_foot(phase_of_corrupted_foot: float) -> np.ndarray:
    """Velocity estimate after a standing run, with and without leg 0's kinematics badly corrupted."""
    results = []
    for corrupt in (False, True):
        rng = np.random.default_rng(3)
        kf = LinearKFEstimator(EstimatorConfig(dt_s=DT_S))
        p = np.array([0.0, 0.0, 0.29])
        feet_world = np.c_[STAND_FEET_BODY[:, :2], np.zeros(NUM_LEGS)]
        kf.reset(p, foot_positions_world=feet_world)
        phase = np.array([phase_of_corrupted_foot, 0.5, 0.5, 0.5])
        for _ in range(200):
            foot_rel, foot_vel = stance_inputs(np.eye(3), np.zeros(3), p, np.zeros(3), feet_world, rng)
            if corrupt:
                foot_rel[0] += [0.05, -0.05, 0.05]
                foot_vel[0] += [2.0, -2.0, 1.0]
            kf.update(np.eye(3), np.zeros(3), np.zeros(3), foot_rel, foot_vel, phase)
        results.append(kf.velocity_world)
    return results[1] - results[0]


def test_swing_foot_does_not_pull_velocity_estimate():
    swing_shift = np.linalg.norm(run_with_corrupted_foot(0.0))
    stance_shift = np.linalg.norm(run_with_corrupted_foot(0.5))
    assert swing_shift < 1e-3  # m/s
    assert stance_shift > 0.1  # the same corruption on a trusted foot does pull it


@pytest.mark.parametrize("bad_index", range(6))
@pytest.mark.parametrize("bad_value", [np.nan, np.inf])
def test_non_finite_input_raises_naming_it(bad_index, bad_value):
    names = ("imu_quat", "gyro", "accel", "foot_rel_body", "foot_vel_rel_body", "contact_phase")
    inputs = [np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, GRAVITY_MPS2]), STAND_FEET_BODY.copy(),
              np.zeros((4, 3)), np.full(4, 0.5)]
    inputs[bad_index].flat[-1] = bad_value
    with pytest.raises(ValueError, match=names[bad_index]):
        StateEstimator(EstimatorConfig()).update(*inputs)


def test_component_updates_name_their_bad_input():
    with pytest.raises(ValueError, match="gyro"):
        OrientationEstimator().update(np.array([1.0, 0, 0, 0]), np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="zero norm"):
        OrientationEstimator().update(np.zeros(4), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="omega_body"):
        LinearKFEstimator(EstimatorConfig()).update(np.eye(3), np.array([np.inf, 0, 0]), np.zeros(3),
                                                    STAND_FEET_BODY, np.zeros((4, 3)), np.full(4, 0.5))


def test_wrong_shape_raises():
    with pytest.raises(ValueError, match="foot_rel_body"):
        StateEstimator(EstimatorConfig()).update(np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                                                 np.zeros((3, 4)), np.zeros((4, 3)), np.zeros(4))


def test_config_loads_from_mapping_and_checks_window():
    config = from_mapping(EstimatorConfig, {"dt_s": 0.001, "foot_sensor_noise_velocity": 0.2})
    assert config.dt_s == 0.001 and config.foot_sensor_noise_velocity == 0.2
    with pytest.raises(ValueError, match="trust_window"):
        EstimatorConfig(trust_window=0.7)


class DenseReferenceKF:
    """The facts' 18-state, 28-measurement KF written out plainly, to check the fast form against."""

    def __init__(self, config: EstimatorConfig, position: np.ndarray):
        c, dt, eye = config, config.dt_s, np.eye(3)
        self.config = config
        self.x = np.concatenate([position, np.zeros(3), np.tile([position[0], position[1], 0.0], NUM_LEGS)])
        self.P = c.initial_covariance * np.eye(18)
        self.A = np.eye(18)
        self.A[0:3, 3:6] = dt * eye
        self.C = np.zeros((28, 18))
        for i in range(NUM_LEGS):
            self.C[3 * i : 3 * i + 3, 0:3] = eye
            self.C[3 * i : 3 * i + 3, 6 + 3 * i : 9 + 3 * i] = -eye
            self.C[12 + 3 * i : 15 + 3 * i, 3:6] = eye
            self.C[24 + i, 8 + 3 * i] = 1.0
        self.q = np.r_[np.full(3, dt / 20 * c.imu_process_noise_position),
                       np.full(3, dt * 9.8 / 20 * c.imu_process_noise_velocity),
                       np.full(12, dt * c.foot_process_noise_position)]
        self.r = np.r_[np.full(12, c.foot_sensor_noise_position), np.full(12, c.foot_sensor_noise_velocity),
                       np.full(4, c.foot_height_sensor_noise)]

    def update(self, R_wb, omega_body, accel_world, foot_rel, foot_vel, phase):
        c = self.config
        trust = contact_trust(phase, c.trust_window)
        q, r = self.q.copy(), self.r.copy()
        for i in range(NUM_LEGS):
            scale = 1.0 + (1.0 - trust[i]) * c.high_suspect_number
            q[6 + 3 * i : 9 + 3 * i] *= scale
            r[12 + 3 * i : 15 + 3 * i] *= scale
            r[24 + i] *= scale
        self.x = self.A @ self.x
        self.x[3:6] += c.dt_s * accel_world
        P = self.A @ self.P @ self.A.T + np.diag(q)
        y = np.zeros(28)
        for i in range(NUM_LEGS):
            p_world = R_wb @ foot_rel[i]
            y[3 * i : 3 * i + 3] = -p_world
            leg_velocity = -R_wb @ (np.cross(omega_body, foot_rel[i]) + foot_vel[i])
            y[12 + 3 * i : 15 + 3 * i] = (1 - trust[i]) * self.x[3:6] + trust[i] * leg_velocity
            y[24 + i] = (1 - trust[i]) * (self.x[2] + p_world[2])
        S = self.C @ P @ self.C.T + np.diag(r)
        K = P @ self.C.T @ np.linalg.inv(S)
        self.x = self.x + K @ (y - self.C @ self.x)
        P = (np.eye(18) - K @ self.C) @ P
        P = 0.5 * (P + P.T)
        if np.linalg.det(P[0:2, 0:2]) > 1e-6:
            P[0:2, 2:] = 0.0
            P[2:, 0:2] = 0.0
            P[0:2, 0:2] /= 10.0
        self.P = P


def test_fast_kf_matches_dense_reference():
    rng = np.random.default_rng(4)
    config = EstimatorConfig(dt_s=DT_S)
    p0 = np.array([0.1, -0.2, 0.3])
    fast, reference = LinearKFEstimator(config), DenseReferenceKF(config, p0)
    fast.reset(p0)
    phases = rng.choice([0.0, 0.05, 0.15, 0.5, 0.85, 0.97, 1.0], size=(300, NUM_LEGS))
    for phase in phases:
        R_wb = quat_to_rotation(rng.normal(size=4))
        inputs = (R_wb, rng.normal(0, 1, 3), rng.normal(0, 2, 3), STAND_FEET_BODY + rng.normal(0, 0.02, (4, 3)),
                  rng.normal(0, 0.3, (4, 3)), phase)
        fast.update(*inputs)
        reference.update(*inputs)
    x_reference = reference.x
    np.testing.assert_allclose(fast.position, x_reference[0:3], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.velocity_world, x_reference[3:6], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.foot_positions_world, x_reference[6:].reshape(4, 3), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.covariance, reference.P, rtol=1e-7, atol=1e-12)
