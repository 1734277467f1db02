"""The compiled robot tick against its numpy reference: same inputs, same numbers."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from robot_sim.linear_kf import EstimatorConfig, LinearKFEstimator
from robot_sim.estimator_kernel import CompiledEstimator
from robot_sim.kinematics import LegGeometry, contact_point, foot_position_and_jacobian, shank_angular_velocity
from robot_sim.leg_control import leg_torques
from robot_sim.orientation import quat_to_rotation
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

COMMAND = np.array([0.3, 1.0, 0.1])  # turning trot with a lateral part: every term of the leg side is active
ONE_SECOND_TICKS = 500


SPARSE_MPC = {"locomotion": {"mpc": {"formulation": "sparse"}}}  # the same MPC on both sides


def _pair(overrides: dict | None = None):
    """A reference and a compiled simulation of the same scenario, seed and MPC, both stood up."""
    scenario = load_scenario(overrides={**SPARSE_MPC, **(overrides or {})})
    sims = [build_simulation(scenario, seed=3, backend=backend) for backend in ("reference", "compiled")]
    for sim in sims:
        sim.reset()
    return sims


def test_compiled_trajectory_equals_the_reference_over_one_second():
    reference, compiled = _pair()
    for _ in range(ONE_SECOND_TICKS):
        a, b = reference.step(COMMAND), compiled.step(COMMAND)
    np.testing.assert_allclose(compiled.plant.data.qpos, reference.plant.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.plant.data.qvel, reference.plant.data.qvel, rtol=0, atol=1e-9)
    for field in ("position", "velocity_world", "velocity_body", "rpy", "foot_positions_world"):
        np.testing.assert_allclose(getattr(b.estimate, field), getattr(a.estimate, field), rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.estimator.kf.covariance, reference.estimator.kf.covariance, rtol=1e-9, atol=1e-12)


def test_compiled_trajectory_equals_the_reference_with_the_slip_gate_on_slippery_ground():
    reference, compiled = _pair({"estimator": SLIP_GATE, "robot": {"ground_friction": 0.3}})
    for _ in range(ONE_SECOND_TICKS // 2):
        a, b = reference.step(COMMAND), compiled.step(COMMAND)
    np.testing.assert_allclose(compiled.plant.data.qpos, reference.plant.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.estimate.velocity_world, a.estimate.velocity_world, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.estimator.kf.covariance, reference.estimator.kf.covariance, rtol=1e-9, atol=1e-12)


def test_compiled_trajectory_equals_the_reference_with_encoder_noise():
    reference, compiled = _pair({"imu": {"encoder_angle_noise_rad": 0.001, "encoder_speed_noise_rps": 0.01}})
    for _ in range(100):
        reference.step(COMMAND), compiled.step(COMMAND)
    np.testing.assert_allclose(compiled.plant.data.qpos, reference.plant.data.qpos, rtol=0, atol=1e-9)


SLIP_GATE = {"slip_gate_start_mps": 0.3, "slip_gate_full_mps": 0.6}


@pytest.mark.parametrize("gate", [{}, SLIP_GATE, {"slip_gate_start_mps": 0.5, "slip_gate_full_mps": 0.5}],
                         ids=["no gate", "slip gate", "hard slip gate"])
def test_compiled_estimator_matches_the_reference_filter_on_random_inputs(gate):
    """Kinematics, orientation and one KF step on arbitrary (not walking) inputs, from the same P and X."""
    rng = np.random.default_rng(0)
    config, geometry = EstimatorConfig(**gate), LegGeometry()
    hips = geometry.hip_positions()
    reference_kf = LinearKFEstimator(config)
    compiled = CompiledEstimator(LinearKFEstimator(config), geometry, hips, 0.02)
    sensordata = np.zeros(10)
    for trial in range(20):
        q, qd = rng.uniform(-1.0, 1.0, 12), rng.uniform(-5.0, 5.0, 12)
        quat = rng.normal(size=4)
        sensordata[:4], sensordata[4:] = quat / np.linalg.norm(quat), rng.normal(size=6)
        noise, phase = rng.uniform(-1.0, 1.0, 9), rng.uniform(0.0, 1.0, 4) * (rng.random(4) < 0.7)
        for mine, theirs in zip(compiled.kf.compiled_arrays(), reference_kf.compiled_arrays()):
            mine[:] = theirs
        estimate = compiled.update(sensordata, np.array([0, 4, 7]), noise, np.full(9, 0.01), q, qd, phase)
        imu_quat, gyro = compiled.imu[:4], compiled.imu[4:7]
        foot_leg, jacobian = foot_position_and_jacobian(geometry, q.reshape(4, 3))
        foot_vel = np.matmul(jacobian, qd.reshape(4, 3)[:, :, None])[:, :, 0]
        down = -quat_to_rotation(imu_quat)[2]
        rel, vel = contact_point(hips + foot_leg, foot_vel, shank_angular_velocity(q.reshape(4, 3), qd.reshape(4, 3)),
                                 down, 0.02)
        np.testing.assert_allclose(compiled.contact, np.hstack([rel, vel]), atol=1e-12)
        np.testing.assert_allclose(compiled.legs[:, 9:].reshape(4, 3, 3), jacobian, atol=1e-12)
        assert abs(np.linalg.norm(estimate.quat_wxyz) - 1.0) < 1e-12
        reference_kf.update(estimate.R_wb, gyro, estimate.accel_world, rel, vel, phase)
        np.testing.assert_allclose(estimate.position, reference_kf.position, rtol=0, atol=1e-10)
        np.testing.assert_allclose(estimate.velocity_world, reference_kf.velocity_world, rtol=0, atol=1e-10)
        np.testing.assert_allclose(compiled.kf.compiled_arrays()[1], reference_kf.compiled_arrays()[1], rtol=1e-9,
                                   atol=1e-12)


def test_compiled_leg_side_matches_the_reference_leg_command():
    _, sim = _pair()
    for _ in range(37):
        sim.step(COMMAND)
    locomotion = sim.locomotion
    q, qd = sim.plant.encoders()
    estimate = sim.compiled.update(sim.plant.sensordata_view, sim.plant.imu_addresses, np.zeros(9),
                                   sim.plant.noise_bounds, q, qd, locomotion.gait.stance_progress())
    fields = ("v_des", "position_des", "forces_world", "swing_start", "was_stance", "attitude_integral", "footholds")
    legs, saved, tick = sim.compiled.legs.copy(), {name: copy.deepcopy(getattr(locomotion, name)) for name in fields}, \
        (locomotion.tick, locomotion.gait.tick)
    assert locomotion.tick % locomotion.config.mpc.iterations_between_mpc != 0  # no MPC solve in this tick
    torque = np.zeros(12)
    locomotion.step_compiled(estimate, legs, COMMAND, qd, torque)
    compiled_command = copy.deepcopy(locomotion.command)
    locomotion.__dict__.update(saved)
    locomotion.tick, locomotion.gait.tick = tick
    command = locomotion.step(estimate, legs[:, 6:9].copy(), COMMAND)
    expected = leg_torques(command, q.reshape(4, 3), qd.reshape(4, 3), legs[:, 0:3], legs[:, 3:6],
                           legs[:, 9:].reshape(4, 3, 3)).ravel()
    np.testing.assert_allclose(torque, expected, rtol=0, atol=1e-9)
    for field in ("p_des", "v_des", "force_ff"):
        np.testing.assert_allclose(getattr(compiled_command, field), getattr(command, field), rtol=0, atol=1e-12)


def test_compiled_motor_model_matches_the_reference():
    sim = build_simulation(load_scenario(), seed=0)
    rng = np.random.default_rng(2)
    desired, speed = rng.uniform(-40.0, 40.0, 12), rng.uniform(-60.0, 60.0, 12)
    sim.plant.joint_speed_view[:] = speed
    sim.plant.step_compiled(desired)
    np.testing.assert_array_equal(sim.plant.data.ctrl[sim.plant.actuator_ids], sim.plant.motors.torque(desired, speed))


def test_an_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend must be one of"):
        build_simulation(load_scenario(), seed=0, backend="fortran")


def test_a_non_finite_sensor_reading_is_refused_by_the_compiled_estimator():
    config, geometry = EstimatorConfig(), LegGeometry()
    compiled = CompiledEstimator(LinearKFEstimator(config), geometry, geometry.hip_positions(), 0.02)
    sensordata = np.array([1.0, 0, 0, 0, 0, 0, 0, 0, 0, 9.81])
    q = np.zeros(12)
    q[4] = np.nan
    before = compiled.kf.state_rows()
    with pytest.raises(ValueError, match="not finite"):
        compiled.update(sensordata, np.array([0, 4, 7]), np.zeros(9), np.zeros(9), q, np.zeros(12), np.zeros(4))
    np.testing.assert_array_equal(compiled.kf.state_rows(), before)
