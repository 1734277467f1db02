"""The MJCF model against the published Mini Cheetah numbers, and the motor model."""

import mujoco
import numpy as np
import pytest

from robot_sim.actuator import MotorModel
from robot_sim.constants import NUM_LEGS, foot_name, joint_names
from robot_sim.kinematics import foot_position_and_jacobian
from robot_sim.model import build_mjcf, physical_inertia
from robot_sim.payload import WaterBoxConfig, slosh_mode, slosh_model
from robot_sim.robot_config import ActuatorConfig, RobotConfig

PUBLISHED_TOTAL_MASS_KG = 8.912


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(build_mjcf(RobotConfig()))


def test_total_mass_matches_published_within_one_percent(model):
    assert sum(model.body_mass) == pytest.approx(PUBLISHED_TOTAL_MASS_KG, rel=0.01)


def test_armature_is_reflected_rotor_inertia(model):
    armature = {name: model.dof_armature[model.joint(name).dofadr[0]] for name in joint_names()}
    assert armature["FR_abad"] == pytest.approx(6.0**2 * 63e-6)
    assert armature["HL_knee"] == pytest.approx(9.33**2 * 63e-6)


def test_torque_limits_are_spine_board_clamps(model):
    limits = {name: model.actuator_ctrlrange[model.actuator(name).id, 1] for name in joint_names()}
    assert (limits["FL_abad"], limits["FL_hip"], limits["FL_knee"]) == (17.0, 17.0, 26.0)


def test_physical_inertia_only_raises_the_violating_moment():
    thigh = np.array(RobotConfig().thigh.inertia)
    fixed = physical_inertia(thigh)
    moments = np.linalg.eigvalsh(np.array([[fixed[0], fixed[3], fixed[4]], [fixed[3], fixed[1], fixed[5]],
                                           [fixed[4], fixed[5], fixed[2]]]))
    assert moments[0] + moments[1] >= moments[2] - 1e-12
    assert np.allclose(physical_inertia(np.array([1.0, 1.0, 1.0, 0, 0, 0])), [1, 1, 1, 0, 0, 0])


def test_analytic_kinematics_match_the_mjcf_feet(model):
    """The controller's leg kinematics and the simulated model agree on where each foot is."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    q = rng.uniform([-0.4, -1.2, 0.5], [0.4, 0.4, 2.2], size=(NUM_LEGS, 3))
    data.qpos[[model.joint(n).qposadr[0] for n in joint_names()]] = q.ravel()
    data.qpos[3:7] = [1, 0, 0, 0]
    mujoco.mj_kinematics(model, data)
    trunk = data.xpos[model.body("trunk").id]
    hips = RobotConfig().geometry.hip_positions()
    analytic, _ = foot_position_and_jacobian(RobotConfig().geometry, q)
    for leg in range(NUM_LEGS):
        site = data.site_xpos[model.site(foot_name(leg)).id] - trunk
        assert np.allclose(site, hips[leg] + analytic[leg], atol=1e-9)


def test_motor_model_passes_torque_at_rest_and_loses_it_at_speed():
    motors = MotorModel(ActuatorConfig())
    desired = np.full(12, 10.0)
    at_rest = motors.torque(desired, np.zeros(12))
    assert np.allclose(at_rest, 10.0)
    no_load_speed = 24.0 / (motors.gear * 0.05 * 2.0)
    at_no_load = motors.torque(desired, no_load_speed)
    assert np.all(np.abs(at_no_load) < 1e-9)
    assert np.all(motors.torque(np.full(12, 100.0), np.zeros(12)) <= motors.joint_limit + 1e-12)


def test_slosh_mode_matches_the_rectangular_tank_formula():
    mode = slosh_mode(0.22, 0.06)
    ratio = np.pi * 0.06 / 0.22
    assert mode.frequency_hz == pytest.approx(np.sqrt(np.pi * 9.81 / 0.22 * np.tanh(ratio)) / (2 * np.pi))
    assert 0.0 < mode.mass_fraction < 1.0
    deep = slosh_mode(0.22, 1.0)
    assert deep.mass_fraction < mode.mass_fraction  # deep water moves mostly rigidly


def test_water_box_adds_its_mass_and_two_slide_joints():
    box = WaterBoxConfig(enabled=True)
    model = mujoco.MjModel.from_xml_string(build_mjcf(RobotConfig(), box))
    water = slosh_model(box).water_mass_kg
    assert sum(model.body_mass) == pytest.approx(PUBLISHED_TOTAL_MASS_KG + water + box.container_mass_kg)
    assert model.joint("slosh_x").type == mujoco.mjtJoint.mjJNT_SLIDE
    assert model.jnt_stiffness[model.joint("slosh_y").id] > model.jnt_stiffness[model.joint("slosh_x").id]
