"""Disturbance schedule: the gravity sway and its on/off cycle."""

from __future__ import annotations

import numpy as np
import pytest

from robot_sim.disturbances import DisturbanceConfig, DisturbanceSchedule, GravityConfig

BASE = np.array([0.0, 0.0, -9.81])


def _schedule(**gravity) -> DisturbanceSchedule:
    """A schedule with the sway enabled and the given gravity fields."""
    return DisturbanceSchedule(DisturbanceConfig(gravity=GravityConfig(enabled=True, **gravity)), 0.001)


def test_the_sway_follows_its_sine():
    schedule = _schedule()
    np.testing.assert_allclose(schedule.gravity(0.75), BASE + [0.0, 1.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(schedule.gravity(2.25), BASE - [0.0, 1.5, 0.0], atol=1e-12)


def test_a_cycled_sway_is_on_for_on_s_of_each_cycle():
    schedule = _schedule(cycle_s=60.0, on_s=30.0)
    np.testing.assert_allclose(schedule.gravity(60.75), BASE + [0.0, 1.5, 0.0], atol=1e-9)
    np.testing.assert_array_equal(schedule.gravity(30.75), BASE)
    np.testing.assert_array_equal(schedule.gravity(119.99), BASE)


def test_an_on_time_longer_than_the_cycle_is_refused():
    with pytest.raises(ValueError, match="on_s 90.0 s must lie in"):
        _schedule(cycle_s=60.0, on_s=90.0)


def test_a_push_spreads_its_impulse_over_its_duration():
    """A push (duration_s > 0) gives J / duration_s of force for duration_s, then nothing; a kick one step."""
    from robot_sim.disturbances import ImpulseEvent
    from robot_sim.simulation import build_simulation
    from robot_sim.scenario import ScenarioConfig
    import dataclasses
    push = ImpulseEvent(0.1, (0.0, 3.0, 0.0), "world", duration_s=0.5)
    scenario = dataclasses.replace(ScenarioConfig(), disturbances=DisturbanceConfig(impulses=(push,)))
    sim = build_simulation(scenario, seed=0)
    sim.reset()
    forces = []
    for _ in range(400):  # 0.8 s of 2 ms control ticks
        sim.step(np.array([0.0, 0.0, 0.0]))
        forces.append(sim.plant.data.xfrc_applied[sim.plant.trunk_id, 1])
    forces = np.array(forces)
    assert np.count_nonzero(forces) == pytest.approx(250, abs=1)  # 0.5 s of 2 ms ticks
    np.testing.assert_allclose(forces[forces != 0.0], 6.0)  # 3 N s over 0.5 s
    assert forces[-1] == 0.0


def test_a_negative_push_duration_is_refused():
    from robot_sim.disturbances import ImpulseEvent
    with pytest.raises(ValueError, match="duration_s must not be negative"):
        ImpulseEvent(1.0, (0.0, 1.0, 0.0), duration_s=-1.0)
