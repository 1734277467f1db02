"""Convex MPC: physical sanity on a standing problem and solver tolerance on recorded problems."""

import dataclasses

import numpy as np
import pytest

from robot_sim.cmpc import ConvexMpc, ConvexMpcConfig, MpcProblem
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

CONTROL_DT_S = 0.002
FORCE_AGREEMENT_N = 1.0
HIPS = np.array([[0.19, -0.11, -0.29], [0.19, 0.11, -0.29], [-0.19, -0.11, -0.29], [-0.19, 0.11, -0.29]])


def _standing_problem(contacts: np.ndarray, horizon: int = 10) -> MpcProblem:
    x0 = np.zeros(13); x0[5] = 0.29; x0[12] = -9.81
    reference = np.zeros((horizon, 12)); reference[:, 5] = 0.29
    return MpcProblem(x0, reference, HIPS, 0.0, np.tile(contacts, (horizon, 1)))


def test_standing_forces_carry_the_weight_inside_the_cone():
    """About the weight; a little more in the first step, because with no terminal cost and a
    force penalty the plan lets the body sink late in the horizon and lifts it early."""
    config = ConvexMpcConfig()
    forces = ConvexMpc(config, CONTROL_DT_S).solve(_standing_problem(np.ones(4, dtype=bool)))
    weight = config.mass_kg * 9.81
    assert weight <= forces[:, 2].sum() <= 1.15 * weight
    mu = config.friction_coefficient
    assert np.all(np.abs(forces[:, :2]) <= mu * forces[:, 2:3] + 1e-3)
    assert np.all(forces[:, 2] <= config.max_normal_force_n + 1e-3)


def test_swing_feet_get_no_force():
    contacts = np.array([True, False, False, True])
    forces = ConvexMpc(ConvexMpcConfig(), CONTROL_DT_S).solve(_standing_problem(contacts))
    assert np.allclose(forces[1], 0.0, atol=1e-3) and np.allclose(forces[2], 0.0, atol=1e-3)
    assert forces[[0, 3], 2].sum() > 50.0


def test_discrete_model_integrates_gravity_exactly():
    mpc = ConvexMpc(ConvexMpcConfig(), CONTROL_DT_S)
    a, _ = mpc.discrete_model(HIPS, 0.3)
    x = np.zeros(13); x[12] = -9.81
    dt = mpc.dt
    assert (a @ x)[5] == pytest.approx(-0.5 * 9.81 * dt**2)
    assert (a @ x)[11] == pytest.approx(-9.81 * dt)


def _recorded_problems(count: int) -> list[MpcProblem]:
    """Problems from a real trot with turns, recorded at every solve."""
    sim = build_simulation(load_scenario(), seed=1)
    sim.reset()
    problems, solve = [], sim.locomotion.mpc.solve

    def recording(problem):
        problems.append(problem)
        return solve(problem)

    sim.locomotion.mpc.solve = recording
    command = np.array([0.5, 1.0, 0.2])
    while len(problems) < count and not sim.fallen:
        sim.step(command)
    return problems


def test_operational_tolerance_agrees_with_a_tight_solve_within_one_newton():
    problems = _recorded_problems(60)
    operational = ConvexMpc(ConvexMpcConfig(), CONTROL_DT_S)  # warm-started in sequence, as in use
    tight_config = dataclasses.replace(ConvexMpcConfig(), solver_eps=1e-10, solver_max_iter=200_000)
    worst = 0.0
    for problem in problems:
        fast = operational.solve(problem)
        exact = ConvexMpc(tight_config, CONTROL_DT_S).solve(problem)
        worst = max(worst, float(np.abs(fast - exact).max()))
    assert operational.failures == 0
    assert worst < FORCE_AGREEMENT_N, f"worst force difference {worst:.3f} N"
