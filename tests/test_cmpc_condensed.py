"""Condensed convex MPC: the same optimum as the sparse QP on recorded trot, turn and lateral problems."""

import dataclasses
from unittest import mock

import numpy as np
import pytest

from robot_sim.cmpc import ConvexMpcConfig, MpcProblem
from robot_sim.cmpc_condensed import CondensedConvexMpc, power_coefficients, powers_times
from robot_sim.cmpc_record import record_all, recording_control_dt_s, tight_reference_forces
from robot_sim.cmpc_solvers import SOLVERS, DaqpSolver

FORCE_AGREEMENT_N = 1.0
MIN_PROBLEMS = 500
CONSTRAINT_SLACK_N = 1e-6
HIPS = np.array([[0.19, -0.11, -0.29], [0.19, 0.11, -0.29], [-0.19, -0.11, -0.29], [-0.19, 0.11, -0.29]])


@pytest.fixture(scope="module")
def recorded():
    """Problems of the trot, turn, lateral and mixed runs, their tight forces, and the control period."""
    by_command = record_all()
    problems = [problem for run in by_command.values() for problem in run]
    control_dt_s = recording_control_dt_s()
    return problems, tight_reference_forces(problems, control_dt_s), control_dt_s, by_command


def _solve_all(config: ConvexMpcConfig, problems, control_dt_s: float) -> tuple[np.ndarray, CondensedConvexMpc]:
    """Forces of every problem, solved in sequence by one condensed MPC (as in use)."""
    mpc = CondensedConvexMpc(config, control_dt_s)
    return np.array([mpc.solve(problem) for problem in problems]), mpc


def test_recording_covers_every_command(recorded):
    problems, _, _, by_command = recorded
    assert len(problems) >= MIN_PROBLEMS
    assert set(by_command) >= {"trot", "turn", "lateral"}
    assert all(len(run) > 0 for run in by_command.values())


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_every_solver_agrees_with_the_tight_sparse_solve_within_one_newton(recorded, solver):
    pytest.importorskip(solver)
    problems, tight, control_dt_s, _ = recorded
    forces, mpc = _solve_all(dataclasses.replace(ConvexMpcConfig(), solver=solver), problems, control_dt_s)
    worst = float(np.abs(forces - tight).max())
    assert mpc.failures == 0
    assert worst < FORCE_AGREEMENT_N, f"{solver}: worst force difference {worst:.3f} N"


def test_default_solver_gives_zero_swing_forces_inside_the_cone(recorded):
    problems, _, control_dt_s, _ = recorded
    config = ConvexMpcConfig()
    forces, _ = _solve_all(config, problems, control_dt_s)
    swing = ~np.array([problem.contacts[0] for problem in problems])
    assert np.all(forces[swing] == 0.0)
    mu, normal = config.friction_coefficient, forces[..., 2]
    assert np.all(np.abs(forces[..., :2]) <= mu * normal[..., None] + CONSTRAINT_SLACK_N)
    assert np.all((normal >= -CONSTRAINT_SLACK_N) & (normal <= config.max_normal_force_n + CONSTRAINT_SLACK_N))


def test_condensed_cost_is_the_sparse_cost_of_the_rolled_out_states(recorded):
    """0.5 U'HU + g'U equals the state and force cost of the rollout, up to the cost of U = 0."""
    problems, _, control_dt_s, _ = recorded
    config, problem = ConvexMpcConfig(), problems[7]
    mpc = CondensedConvexMpc(config, control_dt_s)
    hessian, gradient, columns = mpc.condensed_qp(problem)
    weights = np.array([*config.state_weights, 0.0])
    a, b = mpc.discrete_model(problem.foot_offsets_world, problem.yaw)
    reference = np.concatenate([problem.reference, np.zeros((mpc.horizon, 1))], axis=1)

    def rollout_cost(inputs: np.ndarray) -> float:
        x, cost = problem.x0, 0.0
        for step, u in enumerate(inputs.reshape(mpc.horizon, -1)):
            x = a @ x + b @ u
            cost += float(weights @ (x - reference[step]) ** 2 + config.force_weight * u @ u)
        return cost

    stance = np.random.default_rng(0).normal(scale=20.0, size=columns.size)
    inputs = np.zeros(mpc.horizon * b.shape[1]); inputs[columns] = stance
    quadratic = 0.5 * stance @ hessian @ stance + gradient @ stance
    assert quadratic == pytest.approx(rollout_cost(inputs) - rollout_cost(np.zeros_like(inputs)), rel=1e-9)


def test_closed_form_powers_of_the_model_match_repeated_products():
    a, b = CondensedConvexMpc(ConvexMpcConfig(), 0.002).discrete_model(HIPS, 0.4)
    steps, pairs = power_coefficients(10)
    for matrix in (b, np.arange(13.0)):
        stacked = powers_times(a, matrix, steps, pairs)
        for exponent, product in enumerate(stacked):
            assert np.allclose(product, np.linalg.matrix_power(a, exponent) @ matrix, rtol=1e-12, atol=1e-14)


def test_no_foot_in_contact_gives_zero_forces_without_a_failure():
    horizon = ConvexMpcConfig().horizon
    problem = MpcProblem(np.zeros(13), np.zeros((horizon, 12)), HIPS, 0.0, np.zeros((horizon, 4), dtype=bool))
    mpc = CondensedConvexMpc(ConvexMpcConfig(), 0.002)
    assert np.all(mpc.solve(problem) == 0.0) and mpc.failures == 0


def test_solver_failure_falls_back_to_sharing_the_weight(recorded):
    problems, _, control_dt_s, _ = recorded
    config, problem = ConvexMpcConfig(), problems[0]
    mpc = CondensedConvexMpc(config, control_dt_s)
    mpc._solver = mock.Mock(spec=DaqpSolver)
    mpc._solver.solve.return_value = None
    forces = mpc.solve(problem)
    assert mpc.failures == 1
    assert forces[:, 2].sum() == pytest.approx(config.mass_kg * 9.81)
    assert np.all(forces[~problem.contacts[0]] == 0.0)


def test_unknown_solver_name_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown convex MPC solver 'qpoases'.*daqp.*osqp.*quadprog"):
        CondensedConvexMpc(dataclasses.replace(ConvexMpcConfig(), solver="qpoases"), 0.002)


def test_bench_section_reports_every_solver_briefly():
    from tools.bench import bench_cmpc

    results = bench_cmpc.run(per_command=3)
    assert results["cmpc_recorded_problems"] == 12
    for name in ("sparse_osqp", "condensed_osqp", "condensed_daqp"):
        assert {f"cmpc_compare_{name}_{figure}" for figure in ("ms_p50", "ms_p99", "force_error_max_n")} <= set(results)
    assert results["cmpc_force_error_max_n"] < FORCE_AGREEMENT_N


def test_the_compiled_build_is_the_numpy_build_to_rounding(recorded):
    """cmpc_kernel.condensed_qp against condensed_qp_reference on every recorded problem.

    Not to the last bit: numpy's own gradient (a dgemv) changes in the last bit with where malloc
    puts its operands, so the oracle is not bit-stable either; 1e-12 relative is rounding.
    """
    problems, _, control_dt_s, _ = recorded
    compiled = CondensedConvexMpc(ConvexMpcConfig(), control_dt_s)
    numpy_build = CondensedConvexMpc(ConvexMpcConfig(), control_dt_s, compiled=False)
    assert compiled.compiled and not numpy_build.compiled
    for problem in problems:
        hessian, gradient, columns = compiled.condensed_qp(problem)
        hessian_ref, gradient_ref, columns_ref = numpy_build.condensed_qp(problem)
        assert np.array_equal(columns, columns_ref)
        assert np.allclose(hessian, hessian_ref, rtol=1e-12, atol=1e-12 * np.abs(hessian_ref).max())
        assert np.allclose(gradient, gradient_ref, rtol=1e-12, atol=1e-12 * np.abs(gradient_ref).max())
    forces = np.array([compiled.solve(problem) for problem in problems])
    forces_ref = np.array([numpy_build.solve(problem) for problem in problems])
    assert float(np.abs(forces - forces_ref).max()) < 1e-9


def test_a_trot_with_the_compiled_build_follows_the_numpy_build():
    """2 s of turning trot: the true trunk position of both builds within 1e-10 m (measured: about 1e-15)."""
    from robot_sim.scenario import load_scenario
    from robot_sim.simulation import build_simulation

    sims = [build_simulation(load_scenario(), seed=0) for _ in range(2)]
    sims[1].locomotion.mpc.compiled = False
    command = np.array([0.3, 1.0, 0.1])
    for sim in sims:
        sim.reset()
    start = sims[0].ground_truth().position_m.copy()
    for _ in range(1000):
        for sim in sims:
            sim.step(command)
    compiled, numpy_build = (sim.ground_truth() for sim in sims)
    assert not any(sim.fallen for sim in sims)
    assert float(np.abs(compiled.position_m - numpy_build.position_m).max()) < 1e-10
    assert float(np.linalg.norm(compiled.position_m[:2] - start[:2])) > 0.5  # it walked: the check compares motion
