"""A worker's reused simulation follows, episode after episode, the trajectory of a new one; a robot in a
batch follows the trajectory it follows alone."""

from __future__ import annotations

import numpy as np
import pytest

from robot_sim.batch import SimulationCache
from robot_sim.batched_simulation import BatchedSimulation
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.pipeline import fit_dmdc, steady_state_episodes, walk_check

ONE_SECOND_TICKS = 500
GRAVITY = "config/scenarios/gravity_fig4.yaml"  # changes the model's gravity during the run
IMPULSES = "config/scenarios/impulses_fig6.yaml"


def _trajectory(sim, command: np.ndarray, ticks: int = ONE_SECOND_TICKS) -> np.ndarray:
    """qpos, qvel and the estimated velocity at every tick."""
    rows = []
    for _ in range(ticks):
        state = sim.step(command)
        rows.append(np.concatenate([sim.plant.data.qpos, sim.plant.data.qvel, state.estimate.velocity_world]))
    return np.array(rows)


def test_a_reused_simulation_equals_a_new_one_for_each_episode():
    cache = SimulationCache()
    episodes = [(GRAVITY, 11, [0.0, 0.5, 0.0], 2000), (GRAVITY, 12, [0.3, 1.0, 0.1], ONE_SECOND_TICKS),
                (None, 5, [0.0, 1.0, 0.0], 300), (None, 6, [-0.5, 0.2, 0.3], ONE_SECOND_TICKS)]
    for path, seed, command, ticks in episodes:
        scenario = load_scenario(path)
        reused, _ = cache.start(scenario, seed)
        fresh = build_simulation(scenario, seed)
        fresh.reset()
        command = np.array(command)
        np.testing.assert_allclose(_trajectory(reused, command, ticks), _trajectory(fresh, command, ticks),
                                   rtol=0, atol=1e-9)
    assert cache.built == 2  # one simulation per scenario, not per episode


def test_a_gravity_run_does_not_leak_into_the_next_episode():
    cache = SimulationCache()
    scenario = load_scenario(GRAVITY)
    sim, _ = cache.start(scenario, 1)
    built_gravity = sim.plant.model.opt.gravity.copy()
    _trajectory(sim, np.zeros(3), 1500)  # 3 s of the swaying field
    assert not np.allclose(sim.plant.model.opt.gravity, built_gravity)
    sim, _ = cache.start(scenario, 2)
    np.testing.assert_array_equal(sim.plant.model.opt.gravity, built_gravity)


def test_an_impulse_run_reused_after_a_fall_starts_clean():
    cache = SimulationCache()
    scenario = load_scenario(IMPULSES)
    sim, _ = cache.start(scenario, 3)
    sim.plant.apply_impulse(np.array([0.0, 60.0, 0.0]))  # a kick far beyond the Figure 6 ones
    for _ in range(1000):
        sim.step(np.zeros(3))
    assert sim.fallen
    reused, _ = cache.start(scenario, 4)
    fresh = build_simulation(scenario, 4)
    fresh.reset()
    assert not reused.fallen
    np.testing.assert_allclose(_trajectory(reused, np.array([0.0, 1.0, 0.0])),
                               _trajectory(fresh, np.array([0.0, 1.0, 0.0])), rtol=0, atol=1e-9)


FALLS_AT_0_24_S = 115  # episode of collection seed 0 (paper distribution) whose robot falls 0.24 s in


def test_a_robot_in_a_batch_follows_its_single_robot_trajectory():
    scenario = load_scenario()
    seeds, commands = [3, 4, 5], np.array([[0.0, 1.0, 0.0], [0.3, 0.5, -0.2], [-0.8, 1.4, 0.5]])
    batch = BatchedSimulation([build_simulation(scenario) for _ in seeds])
    batch.start(seeds)
    alone = [build_simulation(scenario, seed) for seed in seeds]
    for sim in alone:
        sim.reset()
    rows_batch, rows_alone = [], []
    for _ in range(ONE_SECOND_TICKS):
        batch.step(commands)
        for i, sim in enumerate(alone):
            estimate = sim.step(commands[i]).estimate
            data = batch.simulations[i].plant.data
            rows_batch.append(np.concatenate([data.qpos, data.qvel, batch.estimate[i]]))
            rows_alone.append(np.concatenate([sim.plant.data.qpos, sim.plant.data.qvel, estimate.position,
                                              estimate.velocity_world, estimate.velocity_body, estimate.rpy]))
    rows_batch = np.array(rows_batch)[:, :len(rows_alone[0])]  # estimate vector: position, velocities, rpy first
    np.testing.assert_allclose(rows_batch, np.array(rows_alone), rtol=0, atol=1e-9)
    assert batch.active.all()


def test_a_fall_in_a_batch_is_the_fall_alone_and_leaves_the_others_walking():
    jobs = [(None, 0, index, 1.0, "paper") for index in (0, FALLS_AT_0_24_S, 2)]
    batched = steady_state_episodes.run_episode_batch(jobs)
    assert [steady_state_episodes.is_fall(result) for result in batched] == [False, True, False]
    for job, result in zip(jobs, batched):
        single = steady_state_episodes.run_episode(job)
        assert set(single) == set(result)
        for key in single:
            np.testing.assert_array_equal(result[key], single[key])


def test_collection_batches_equal_single_episodes():
    jobs = [(None, 0, index, 1.0) for index in range(3)]
    batched = steady_state_episodes.run_episode_batch(jobs)
    assert batched[0]["velocity"].shape == (100, 3)
    for job, result in zip(jobs, batched):
        single = steady_state_episodes.run_episode(job)
        assert set(single) == set(result)
        for key in single:
            np.testing.assert_array_equal(result[key], single[key])


def test_walk_check_batches_equal_single_episodes_and_unbatchable_scenarios_run_alone():
    jobs = [(None, 100 + index, [0.2 * index, 0.5, -0.1], 2.5) for index in range(3)] + [(GRAVITY, 7, [0, 0.5, 0], 2.1)]
    batched = walk_check.run_episode_batch(jobs)
    assert batched == [walk_check.run_check_episode(job) for job in jobs]
    assert batched[0]["vx_mae"] > 0


def test_a_batch_refuses_what_it_cannot_run_and_bad_commands():
    with pytest.raises(ValueError, match="scheduled disturbances"):
        BatchedSimulation([build_simulation(load_scenario(GRAVITY))])
    with pytest.raises(ValueError, match="same scenario"):
        BatchedSimulation([build_simulation(), build_simulation(load_scenario(overrides={"robot": {"foot_radius_m": 0.03}}))])
    batch = BatchedSimulation([build_simulation(), build_simulation()])
    batch.start([1, 2])
    with pytest.raises(ValueError, match=r"\(2, 3\) finite numbers"):
        batch.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        batch.step(np.array([[0.0, np.nan, 0.0], [0.0, 0.5, 0.0]]))
    with pytest.raises(ValueError, match="3 seeds for a batch of 2"):
        batch.start([1, 2, 3])


def test_dmdc_kick_runs_batched_equal_the_runs_one_by_one():
    jobs = [(index, command, "adapter/models/mlp_h10.npz", 0, 2.6) for index, command in
            enumerate(fit_dmdc.BASE_COMMANDS[5:8], start=5)]  # 2.6 s: one kick, at 2 s
    batched = fit_dmdc.run_interval_batch(jobs)
    assert [result["index"] for result in batched] == [5, 6, 7] and batched[0]["error"].shape == (130, 3)
    for job, result in zip(jobs, batched):
        single = fit_dmdc.run_interval(job)
        assert set(single) == set(result)
        for key in single:
            np.testing.assert_array_equal(result[key], single[key])
