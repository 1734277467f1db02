"""Closed-loop walks of the real simulator: tracking, estimation, disturbances, determinism, falls."""

import numpy as np
import pytest

from robot_sim.scenario import load_scenario
from robot_sim.simulation import RobotStatus, build_simulation

FORWARD_1MPS = np.array([0.0, 1.0, 0.0])
IN_PLACE = np.zeros(3)


def _walk(sim, command, seconds):
    """Step for ``seconds``; return per-tick (estimated, true) body velocities."""
    estimated, true = [], []
    for _ in range(int(round(seconds / sim.control_dt))):
        state = sim.step(command)
        if sim.fallen:
            break
        estimated.append(state.estimate.velocity_body)
        true.append(sim.ground_truth().velocity_body_mps)
    return np.array(estimated), np.array(true)


def test_stand_up_reaches_the_nominal_height():
    sim = build_simulation(load_scenario(), seed=0)
    state = sim.reset()
    height = sim.ground_truth().position_m[2]
    assert 0.29 <= height <= 0.33  # 0.29 m above the foot centres, plus the 0.02 m foot radius
    assert state.status == RobotStatus.OK and state.time_s == 0.0


def test_same_seed_gives_identical_trajectories():
    finals = []
    for _ in range(2):
        sim = build_simulation(load_scenario(), seed=7)
        sim.reset()
        _walk(sim, np.array([0.3, 0.6, 0.1]), 0.5)
        finals.append(sim.plant.data.qpos.copy())
    assert np.array_equal(finals[0], finals[1])
    sim = build_simulation(load_scenario(), seed=8)
    sim.reset()
    _walk(sim, np.array([0.3, 0.6, 0.1]), 0.5)
    assert not np.array_equal(finals[0], sim.plant.data.qpos)  # IMU noise depends on the seed


def test_trot_at_one_metre_per_second_tracks_and_estimates_velocity():
    """10 s at 1 m/s: tracking within 0.1 m/s and estimator RMS error below 0.05 m/s per axis."""
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    estimated, true = _walk(sim, FORWARD_1MPS, 10.0)
    assert not sim.fallen, sim.fall
    assert abs(true[1000:, 0].mean() - 1.0) < 0.1
    rms = np.sqrt(np.mean((estimated - true) ** 2, axis=0))
    assert np.all(rms < 0.05), f"estimator body-velocity RMS error {rms} m/s"


def test_lateral_impulses_at_one_metre_per_second_do_not_make_it_fall():
    """The paper's Figure 6 schedule: +-4.5 N s sideways at 5, 10, 15, 20 s."""
    impulses = [{"time_s": t, "impulse_ns": [0.0, j, 0.0]} for t, j in ((5, 4.5), (10, 4.5), (15, -4.5), (20, -4.5))]
    scenario = load_scenario(overrides={"disturbances": {"impulses": impulses}})
    sim = build_simulation(scenario, seed=0)
    sim.reset()
    _, true = _walk(sim, FORWARD_1MPS, 22.0)
    assert not sim.fallen, sim.fall
    after_first = true[int(5.0 / sim.control_dt):int(5.3 / sim.control_dt), 1]
    assert after_first.max() > 0.2  # the impulse really hit: 4.5 N s on ~9 kg is ~0.5 m/s


def test_trotting_in_place_with_the_water_box_survives_20_s():
    scenario = load_scenario(overrides={"disturbances": {"water_box": {"enabled": True}}})
    sim = build_simulation(scenario, seed=0)
    sim.reset()
    slosh = sim.plant.model.joint("slosh_y").qposadr[0]
    positions = []
    for _ in range(int(20.0 / sim.control_dt)):
        sim.step(IN_PLACE)
        positions.append(sim.plant.data.qpos[slosh])
        if sim.fallen:
            break
    assert not sim.fallen, sim.fall
    assert np.ptp(positions) > 1e-3  # the water really moves


def test_a_huge_impulse_is_detected_as_a_fall_with_a_reason():
    scenario = load_scenario(overrides={"disturbances": {"impulses": [{"time_s": 0.5, "impulse_ns": [0, 40.0, 0]}]}})
    sim = build_simulation(scenario, seed=0)
    sim.reset()
    _walk(sim, IN_PLACE, 3.0)
    assert sim.fallen
    assert sim.state.status == RobotStatus.FALLEN
    assert any(word in sim.fall for word in ("roll", "pitch", "height", "trunk"))


def test_time_varying_gravity_sways_the_robot_sideways():
    scenario = load_scenario(overrides={"disturbances": {"gravity": {"enabled": True}}})
    sim = build_simulation(scenario, seed=0)
    sim.reset()
    _, true = _walk(sim, FORWARD_1MPS, 6.0)
    assert not sim.fallen, sim.fall
    assert np.ptp(true[1000:, 1]) > 0.1  # lateral velocity oscillates with g_y = 1.5 sin(2 pi t / 3)
    assert sim.plant.model.opt.gravity[1] != 0.0


def test_control_period_must_be_a_whole_number_of_physics_steps():
    scenario = load_scenario(overrides={"control_dt_s": 0.0025, "estimator": {"dt_s": 0.0025}})
    with pytest.raises(ValueError, match="whole number of physics steps"):
        build_simulation(scenario, seed=0)


def test_a_non_finite_or_malformed_command_is_refused_and_the_run_continues():
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    sim.step(FORWARD_1MPS)
    before = sim.plant.data.qpos.copy()
    with pytest.raises(ValueError, match="3 finite numbers"):
        sim.step([0.0, float("nan"), 0.0])
    with pytest.raises(ValueError, match="3 finite numbers"):
        sim.step(FORWARD_1MPS, delta_u=[0.0, 0.1])
    assert np.array_equal(sim.plant.data.qpos, before)  # nothing was stepped
    sim.step(FORWARD_1MPS)
    assert not sim.fallen
