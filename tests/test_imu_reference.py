"""The IMU's attitude reference: the simulator's world frame by default, or a down that follows gravity.

Under a tilted gravity (the suite's slope proxy) a world-frame attitude disagrees with the IMU's own
accelerometer, so the estimator integrates g sin(tilt) as an acceleration and runs slow; an AHRS-like
reference (`ImuConfig.attitude_reference_s` finite) makes attitude, accelerometer and legs agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_sim.imu import GravityReference, ImuConfig, alignment, quat_multiply
from robot_sim.orientation import quat_to_rotation
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

FORWARD_1MPS = np.array([0.0, 1.0, 0.0])
PITCH_DEG = 4.0
WALK_S, SCORED_FROM_S = 5.0, 2.0
DT_S = 0.001


def _tilted_gravity(pitch_deg: float) -> list[float]:
    """Gravity tilted about y: a slope proxy pushing the robot forward."""
    pitch = math.radians(pitch_deg)
    return [9.81 * math.sin(pitch), 0.0, -9.81 * math.cos(pitch)]


def _tilt_scenario(reference_s: float):
    return load_scenario(overrides={
        "imu": {"attitude_reference_s": reference_s},
        "disturbances": {"gravity": {"enabled": True, "base_mps2": _tilted_gravity(PITCH_DEG),
                                     "amplitude_mps2": [0.0, 0.0, 0.0]}}})


def _forward_bias(reference_s: float, backend: str = "compiled") -> float:
    """Mean estimated minus true forward body velocity after the start, walking at 1 m/s under the tilt."""
    sim = build_simulation(_tilt_scenario(reference_s), seed=3, backend=backend)
    sim.reset()
    bias = []
    for tick in range(int(WALK_S / sim.control_dt)):
        state = sim.step(FORWARD_1MPS)
        assert not sim.fallen, sim.fall
        if tick * sim.control_dt >= SCORED_FROM_S:
            bias.append(state.estimate.velocity_body[0] - sim.ground_truth().velocity_body_mps[0])
    return float(np.mean(bias))


def test_alignment_takes_down_to_minus_z_and_is_the_identity_when_level():
    down = np.array(_tilted_gravity(PITCH_DEG)) / 9.81
    R = quat_to_rotation(alignment(down))
    np.testing.assert_allclose(R @ down, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_array_equal(alignment(np.array([0.0, 0.0, -1.0])), [1.0, 0.0, 0.0, 0.0])


def test_reference_converges_with_its_time_constant_and_rotates_the_quaternion():
    reference = GravityReference(0.5, DT_S)
    goal = np.array(_tilted_gravity(PITCH_DEG))
    reference.target(goal)
    sensordata = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(500):  # one time constant
        sensordata[:] = [1.0, 0.0, 0.0, 0.0]
        reference.step(sensordata, slice(0, 4))
    angle = math.degrees(math.acos(float(np.clip(-reference.down[2], -1, 1))))
    assert angle == pytest.approx(PITCH_DEG * (1 - math.exp(-1)), rel=0.02)
    # a body level in the world reads as pitched nose-down by the reference's tilt (gravity leans forward)
    R = quat_to_rotation(sensordata)
    assert math.degrees(math.asin(R[0, 2])) == pytest.approx(angle, rel=1e-6)


def test_world_reference_leaves_the_quaternion_untouched():
    reference = GravityReference(float("inf"), DT_S)
    reference.target(np.array(_tilted_gravity(PITCH_DEG)))
    assert not reference.active


def test_a_negative_time_constant_is_refused():
    with pytest.raises(ValueError, match="attitude_reference_s"):
        ImuConfig(attitude_reference_s=-1.0)


def test_quaternion_product_matches_rotation_product():
    a, b = alignment(np.array([0.3, -0.2, -0.93]) / np.linalg.norm([0.3, -0.2, -0.93])), np.array([0.9, 0.1, 0.3, 0.3])
    b = b / np.linalg.norm(b)
    np.testing.assert_allclose(quat_to_rotation(quat_multiply(a, b)), quat_to_rotation(a) @ quat_to_rotation(b),
                               atol=1e-12)


def test_a_gravity_referenced_imu_removes_the_estimators_slope_bias():
    world = _forward_bias(float("inf"))
    ahrs = _forward_bias(0.5)
    assert world < -0.04  # the world-frame IMU's estimate runs slow (0.08 m/s in the suite's 1 m/s case)
    assert abs(ahrs) < 0.025 and abs(ahrs) < abs(world) / 3  # 0.015 left: the foot-height measure assumes level ground


def test_reference_and_compiled_estimators_read_the_same_rotated_sample():
    scenario = _tilt_scenario(0.5)
    states = []
    for backend in ("reference", "compiled"):
        sim = build_simulation(scenario, seed=5, backend=backend)
        sim.reset()
        for _ in range(400):
            state = sim.step(FORWARD_1MPS)
        states.append(np.concatenate([state.estimate.velocity_body, state.estimate.rpy]))
    np.testing.assert_allclose(states[0], states[1], rtol=0, atol=1e-9)
