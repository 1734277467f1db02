"""The box of water alone: its free sloshing in MuJoCo against the rectangular-tank formulas, mass and energy."""

import math

import mujoco
import numpy as np
import pytest

from robot_sim.payload import WaterBoxConfig, box_alone_mjcf, payload_mass_kg, slosh_mode, slosh_model
from robot_sim.scenario import load_scenario

SCENARIO_BOX = load_scenario("config/scenarios/water_box.yaml").disturbances.water_box
DISPLACEMENT_M = 0.01
DURATION_S = 6.0


def free_oscillation(box: WaterBoxConfig, joint: str) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Displace the sloshing mass along ``joint`` and let go: time, position, velocity, stiffness, mass."""
    model = mujoco.MjModel.from_xml_string(box_alone_mjcf(box))
    data = mujoco.MjData(model)
    address = model.joint(joint).qposadr[0]
    data.qpos[address] = DISPLACEMENT_M
    steps = int(DURATION_S / model.opt.timestep)
    position, velocity = np.empty(steps), np.empty(steps)
    for step in range(steps):
        mujoco.mj_step(model, data)
        position[step], velocity[step] = data.qpos[address], data.qvel[model.joint(joint).dofadr[0]]
    time = np.arange(1, steps + 1) * model.opt.timestep
    return time, position, velocity, float(model.jnt_stiffness[model.joint(joint).id])


def measured_frequency_and_damping(time: np.ndarray, position: np.ndarray) -> tuple[float, float]:
    """Frequency from downward zero crossings, damping ratio from the logarithmic decrement of the peaks."""
    crossings = time[1:][(position[:-1] > 0) & (position[1:] <= 0)]
    period = float(np.mean(np.diff(crossings)))
    peaks = [position[(time >= c) & (time < c + period)].min() for c in crossings[:-1]]
    decrement = math.log(peaks[0] / peaks[-1]) / (len(peaks) - 1)
    return 1.0 / period, decrement / math.sqrt(4 * math.pi**2 + decrement**2)


@pytest.mark.parametrize("joint, length", [("slosh_y", "inner_width_m"), ("slosh_x", "inner_length_m")])
def test_free_sloshing_has_the_tank_formula_frequency_and_the_configured_damping(joint, length):
    box = SCENARIO_BOX
    time, position, _, _ = free_oscillation(box, joint)
    frequency, damping = measured_frequency_and_damping(time, position)
    formula = slosh_mode(getattr(box, length), box.fill_depth_m).frequency_hz
    # omega^2 = (pi g / L) tanh(pi h / L), written out here rather than taken from the code under test
    by_hand = math.sqrt(math.pi * 9.81 / getattr(box, length) * math.tanh(math.pi * box.fill_depth_m
                                                                         / getattr(box, length))) / (2 * math.pi)
    assert formula == pytest.approx(by_hand, rel=1e-3)
    assert frequency == pytest.approx(by_hand, rel=0.01)
    assert damping == pytest.approx(box.damping_ratio, rel=0.1)


def test_free_sloshing_loses_energy_at_the_rate_of_its_damping():
    box = SCENARIO_BOX
    time, position, velocity, stiffness = free_oscillation(box, "slosh_y")
    mass = slosh_model(box).slosh_mass_kg
    energy = 0.5 * stiffness * position**2 + 0.5 * mass * velocity**2
    assert energy[0] == pytest.approx(0.5 * stiffness * DISPLACEMENT_M**2, rel=0.01)
    assert np.all(np.diff(energy) <= 1e-12)  # a damped spring never gains energy
    omega = 2 * math.pi * slosh_model(box).mode_y.frequency_hz
    assert energy[-1] / energy[0] == pytest.approx(math.exp(-2 * box.damping_ratio * omega * time[-1]), rel=0.1)


def test_masses_add_up_and_stay_a_mini_cheetah_payload():
    box = SCENARIO_BOX
    model = mujoco.MjModel.from_xml_string(box_alone_mjcf(box))
    water = slosh_model(box).water_mass_kg
    assert water == pytest.approx(1000.0 * box.inner_length_m * box.inner_width_m * box.fill_depth_m)
    assert sum(model.body_mass) == pytest.approx(water + box.container_mass_kg)
    assert 0.0 < slosh_model(box).slosh_mass_kg < water
    assert payload_mass_kg(box) <= 3.0


def test_sloshing_fraction_has_the_shallow_and_deep_water_limits():
    assert slosh_mode(1.0, 1e-4).mass_fraction == pytest.approx(8 / math.pi**2, rel=1e-4)  # shallow: 81 %
    deep = slosh_mode(0.1, 1.0)
    assert deep.mass_fraction == pytest.approx(8 / math.pi**3 * 0.1 / 1.0, rel=1e-4)  # tanh -> 1
    assert deep.frequency_hz == pytest.approx(math.sqrt(math.pi * 9.81 / 0.1) / (2 * math.pi), rel=1e-4)


def test_a_box_filled_above_its_walls_is_refused():
    with pytest.raises(ValueError, match="fill_depth_m"):
        WaterBoxConfig(enabled=True, fill_depth_m=0.2, wall_height_m=0.1)
