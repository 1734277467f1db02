"""DMDc-MPC on small known systems, checked against an independent Riccati recursion."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.dmdc import DmdcModel
from adapter.tick_benchmark import PART_NAMES, run_tick_benchmark
from adapter.dmdc_mpc import DmdcMpc, MpcConfig, MpcStatus, build_dmdc_mpc
from adapter.mpc_condensed import condensed_matrices, state_weight_matrix, weight_root

# Unstable (eigenvalue 1.15), controllable 3-state, 2-input system.
UNSTABLE_A = np.array([[1.15, 0.2, 0.0], [0.0, 0.95, 0.1], [0.0, 0.0, 0.9]])
UNSTABLE_B = np.array([[0.5, 0.0], [0.0, 1.0], [0.2, 0.3]])
STATE_WEIGHT = np.diag([1.0, 0.5, 0.2])
OFFSET_WEIGHT = np.diag([0.1, 0.2])
HORIZON = 10
BOUND = np.array([0.4, 0.4])


def riccati_tape(A, B, Q, R, horizon, initial_state):
    """Finite-horizon LQR (terminal weight Q, no weight on z_0) by backward Riccati, rolled out forward."""
    cost_to_go = Q.copy()
    gains = []
    for _ in range(horizon):
        gain = np.linalg.solve(R + B.T @ cost_to_go @ B, B.T @ cost_to_go @ A)
        gains.append(gain)
        cost_to_go = Q + A.T @ cost_to_go @ (A - B @ gain)
    state, tape = initial_state.copy(), []
    for gain in reversed(gains):
        tape.append(-gain @ state)
        state = A @ state + B @ tape[-1]
    return np.array(tape)


def make_mpc(bound=BOUND, **config):
    config = MpcConfig(horizon_steps=HORIZON, **config)
    return DmdcMpc(UNSTABLE_A, UNSTABLE_B, STATE_WEIGHT, OFFSET_WEIGHT, bound, config)


def test_condensed_matrices_match_a_brute_force_stacking():
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((4, 4)) * 0.5, rng.standard_normal((4, 2))
    Q = np.diag([1.0, 0.0, 2.0, 0.5])
    R = 0.3 * np.eye(2)
    gamma = np.zeros((HORIZON * 4, HORIZON * 2))
    phi = np.vstack([np.linalg.matrix_power(A, step + 1) for step in range(HORIZON)])
    for row in range(HORIZON):
        for col in range(row + 1):
            gamma[4 * row : 4 * row + 4, 2 * col : 2 * col + 2] = np.linalg.matrix_power(A, row - col) @ B
    stacked_q = np.kron(np.eye(HORIZON), Q)
    hessian, linear_map = condensed_matrices(A, B, weight_root(Q), np.kron(np.eye(HORIZON), R), HORIZON)
    assert np.allclose(hessian, gamma.T @ stacked_q @ gamma + np.kron(np.eye(HORIZON), R), atol=1e-12)
    assert np.allclose(linear_map, gamma.T @ stacked_q @ phi, atol=1e-12)


def test_unconstrained_solutions_match_riccati_when_no_bound_is_active():
    mpc = make_mpc()
    initial_state = np.array([0.1, -0.05, 0.08])
    expected = riccati_tape(UNSTABLE_A, UNSTABLE_B, STATE_WEIGHT, OFFSET_WEIGHT, HORIZON, initial_state)
    assert np.max(np.abs(expected)) < 0.5 * BOUND.min()  # the bounds really are inactive
    assert np.allclose(mpc.solve_unconstrained(initial_state), expected, atol=1e-12)
    result = mpc.solve(initial_state)
    assert result.status is MpcStatus.SOLVED
    assert result.tape.shape == (HORIZON, 2)
    assert result.refined
    assert np.allclose(result.tape, expected, atol=1e-10)
    rough = make_mpc(refine_active_set=False).solve(initial_state)
    assert np.allclose(rough.tape, expected, atol=1e-4) and not rough.refined


@pytest.mark.parametrize("refine", [True, False])
def test_closed_loop_drives_the_unstable_system_to_zero_within_bounds(refine):
    mpc = make_mpc(refine_active_set=refine)
    state = np.array([1.0, -0.5, 0.5])
    applied = []
    for _ in range(80):
        result = mpc.solve(state)
        assert result.status is MpcStatus.SOLVED
        applied.append(result.tape[0])
        state = UNSTABLE_A @ state + UNSTABLE_B @ result.tape[0]
    applied = np.array(applied)
    assert np.all(np.abs(applied) <= BOUND)  # exactly, even when OSQP lands a hair outside
    assert np.any(np.isclose(np.abs(applied), BOUND, atol=1e-6))  # the limits were active early on
    assert np.linalg.norm(state) < 1e-4


def projected_gradient_tape(mpc_problem, initial_state, bound, iterations=20_000):
    """Box-QP minimiser by projected gradient descent on the condensed problem (independent of OSQP)."""
    hessian, linear_map = mpc_problem
    linear_term = linear_map @ initial_state
    step = 1.0 / np.max(np.linalg.eigvalsh(hessian))
    stacked_bound = np.tile(bound, HORIZON)
    offsets = np.zeros(linear_term.size)
    for _ in range(iterations):
        offsets = np.clip(offsets - step * (hessian @ offsets + linear_term), -stacked_bound, stacked_bound)
    return offsets.reshape(HORIZON, -1)


def test_solution_with_active_bounds_matches_projected_gradient():
    initial_state = np.array([1.0, -0.5, 0.5])
    problem = condensed_matrices(
        UNSTABLE_A, UNSTABLE_B, weight_root(STATE_WEIGHT), np.kron(np.eye(HORIZON), OFFSET_WEIGHT), HORIZON
    )
    expected = projected_gradient_tape(problem, initial_state, BOUND)
    result = make_mpc().solve(initial_state)
    assert np.sum(np.isclose(np.abs(expected), 0.4)) >= 2  # several bounds active
    assert result.refined
    assert np.allclose(result.tape, expected, atol=1e-8)


def test_set_model_gives_the_same_solution_as_a_fresh_build():
    mpc = make_mpc()
    initial_state = np.array([0.6, 0.2, -0.4])
    mpc.solve(initial_state)
    new_a = UNSTABLE_A + 0.05 * np.eye(3)
    mpc.set_model(new_a, UNSTABLE_B)
    fresh = DmdcMpc(new_a, UNSTABLE_B, STATE_WEIGHT, OFFSET_WEIGHT, BOUND, MpcConfig(horizon_steps=HORIZON))
    assert np.allclose(mpc.solve(initial_state).tape, fresh.solve(initial_state).tape, atol=1e-10)
    assert np.allclose(mpc.solve_unconstrained(initial_state), fresh.solve_unconstrained(initial_state), atol=1e-12)
    with pytest.raises(ValueError, match="shapes"):
        mpc.set_model(np.eye(4), UNSTABLE_B)


def test_failures_return_a_zero_tape_and_a_status():
    starved = make_mpc(max_iterations=1)
    result = starved.solve(np.array([1.0, -0.5, 0.5]))
    assert result.status is MpcStatus.SOLVER_FAILED
    assert not result.tape.any() and result.tape.shape == (HORIZON, 2)
    invalid = make_mpc().solve(np.array([np.nan, 0.0, 0.0]))
    assert invalid.status is MpcStatus.INVALID_STATE and not invalid.tape.any()


def test_state_weight_on_a_delay_embedding():
    newest = state_weight_matrix(np.array([1.0, 2.0, 3.0]), n_delays=3, weight_all_delays=False)
    assert np.array_equal(np.diag(newest), [1.0, 2.0, 3.0] + [0.0] * 6)
    every = state_weight_matrix(np.array([1.0, 2.0, 3.0]), n_delays=3, weight_all_delays=True)
    assert np.array_equal(np.diag(every), [1.0, 2.0, 3.0] * 3)


def test_build_for_a_30_state_embedding_model():
    rng = np.random.default_rng(1)
    shift = np.eye(30, k=-3)  # older blocks are shifted copies
    state_matrix = shift.copy()
    state_matrix[:3] = 0.1 * rng.standard_normal((3, 30)) + np.eye(3, 30)
    input_matrix = np.zeros((30, 3))
    input_matrix[:3] = 0.5 * np.eye(3)
    model = DmdcModel(A=state_matrix, B=input_matrix, gram=np.eye(33))
    config = MpcConfig()
    result = build_dmdc_mpc(model, config).solve(rng.standard_normal(30))
    assert result.status is MpcStatus.SOLVED
    assert result.tape.shape == (config.horizon_steps, 3)
    assert np.all(np.abs(result.tape) <= np.array(config.max_offset))


def test_tick_benchmark_runs_every_part():
    medians = run_tick_benchmark(num_ticks=20)
    assert set(medians) == set(PART_NAMES)
    assert all(medians[name] > 0.0 for name in PART_NAMES)  # timings themselves are never asserted


RATE = (2.0, 2.0)  # per second; 0.04 per 20 ms step


@pytest.mark.parametrize("playing", [np.zeros(2), np.array([0.3, -0.3])])
def test_rate_limited_tape_moves_at_most_rate_dt_per_step_from_the_playing_offset(playing):
    mpc = make_mpc(max_offset_rate=RATE)
    result = mpc.solve(np.array([2.0, -1.0, 0.5]), playing)
    assert result.status is MpcStatus.SOLVED
    steps = np.diff(np.vstack([playing, result.tape]), axis=0)
    assert np.max(np.abs(steps)) <= 0.04 + 1e-7
    assert np.all(np.abs(result.tape) <= BOUND + 1e-9)
    assert np.max(np.abs(steps)) > 0.039  # the limit is active: the box tape would jump further


def test_rate_limited_refinement_matches_a_tight_osqp_solution():
    state, playing = np.array([2.0, -1.0, 0.5]), np.array([0.1, -0.2])
    refined = make_mpc(max_offset_rate=RATE).solve(state, playing)
    tight = make_mpc(max_offset_rate=RATE, refine_active_set=False, absolute_tolerance=1e-10,
                     relative_tolerance=1e-10, max_iterations=200_000).solve(state, playing)
    assert refined.refined
    np.testing.assert_allclose(refined.tape, tight.tape, atol=1e-6)


def test_a_loose_rate_limit_gives_the_box_solution():
    state = np.array([2.0, -1.0, 0.5])
    box = make_mpc().solve(state)
    loose = make_mpc(max_offset_rate=(1e3, 1e3)).solve(state, np.zeros(2))
    np.testing.assert_allclose(loose.tape, box.tape, atol=1e-6)


def test_rate_limit_must_be_positive_per_input():
    with pytest.raises(ValueError, match="max_offset_rate"):
        make_mpc(max_offset_rate=(1.0, 0.0))
