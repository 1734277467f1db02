"""A worker's reused simulation follows, episode after episode, the trajectory of a new one."""

from __future__ import annotations

import numpy as np

from robot_sim.batch import SimulationCache
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools import collect_steady_state, walk_check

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


def test_collection_batches_equal_single_episodes():
    jobs = [(None, 0, index, 1.0) for index in range(3)]
    batched = collect_steady_state.run_episode_batch(jobs)
    for job, result in zip(jobs, batched):
        single = collect_steady_state.run_episode(job)
        assert set(single) == set(result)
        for key in single:
            np.testing.assert_array_equal(result[key], single[key])


def test_walk_check_batches_equal_single_episodes():
    jobs = [(None, 100 + index, [0.2 * index, 0.5, -0.1], 2.5) for index in range(3)]
    assert walk_check.run_episode_batch(jobs) == [walk_check.run_check_episode(job) for job in jobs]
