"""The paper's DMDc-MPC form, du_0 fixed to the offset playing now, against a brute-force grid solve."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from adapter.dmdc_mpc import DmdcMpc, MpcConfig, MpcStatus
from adapter.policy import make_policy

# Unstable scalar-input system, small enough to grid every free step of the tape.
A = np.array([[1.1, 0.3], [0.0, 0.9]])
B = np.array([[0.2], [1.0]])
Q = np.diag([1.0, 0.5])
R = np.array([[0.1]])
HORIZON = 3
BOUND = 0.5
GRID_POINTS = 501  # per free step: spacing 2e-3 over [-0.5, 0.5]
STEP_S = 0.02


def rollout_cost(initial_state: np.ndarray, tapes: np.ndarray) -> np.ndarray:
    """Cost of many scalar tapes (N, H) by simulating z_{i+1} = A z_i + B du_i, no condensing."""
    state = np.repeat(initial_state[None, :], len(tapes), axis=0)
    cost = np.zeros(len(tapes))
    for step in range(HORIZON):
        state = state @ A.T + tapes[:, step, None] * B[:, 0]
        cost += np.einsum("ni,ij,nj->n", state, Q, state) + R[0, 0] * tapes[:, step] ** 2
    return cost


def grid_solve(initial_state: np.ndarray, first_step: float, rate_step: float | None) -> tuple[np.ndarray, float]:
    """The best tape on a dense grid of du_1, du_2 in the box, du_0 fixed (and rate rows if given)."""
    axis = np.linspace(-BOUND, BOUND, GRID_POINTS)
    free = np.array(list(itertools.product(axis, repeat=HORIZON - 1)))
    tapes = np.column_stack([np.full(len(free), first_step), free])
    if rate_step is not None:
        steps = np.diff(tapes, axis=1)
        tapes = tapes[np.all(np.abs(steps) <= rate_step + 1e-12, axis=1)]
    cost = rollout_cost(initial_state, tapes)
    best = int(np.argmin(cost))
    return tapes[best], float(cost[best])


def make(fix_first_step: bool, rate: float | None = None) -> DmdcMpc:
    """The MPC under test on the small system."""
    config = MpcConfig(horizon_steps=HORIZON, step_s=STEP_S, max_offset=(BOUND,), fix_first_step=fix_first_step,
                       max_offset_rate=None if rate is None else (rate,), absolute_tolerance=1e-9,
                       relative_tolerance=1e-9)
    return DmdcMpc(A, B, Q, R, np.array([BOUND]), config)


@pytest.mark.parametrize("rate", [None, 10.0])  # rate 10 /s * 20 ms = 0.2 per step: rate rows bind
@pytest.mark.parametrize("initial_state, playing", [((0.8, -0.4), 0.1), ((-2.0, 1.5), -0.3), ((3.0, 2.0), 0.45)])
def test_fixed_first_step_matches_a_grid_search(rate, initial_state, playing):
    initial_state = np.array(initial_state)
    result = make(True, rate).solve(initial_state, np.array([playing]))
    assert result.status == MpcStatus.SOLVED and result.refined  # exact on the active set, KKT checked
    tape = result.tape[:, 0]
    assert tape[0] == pytest.approx(playing, abs=1e-9)
    best_tape, best_cost = grid_solve(initial_state, playing, None if rate is None else rate * STEP_S)
    ours = rollout_cost(initial_state, tape[None, :])[0]
    assert ours <= best_cost + 1e-9  # no grid point beats the solver
    assert best_cost - ours < 1e-3 * (1.0 + best_cost)  # and the grid's best is close (it is coarse)
    np.testing.assert_allclose(tape, best_tape, atol=2.5 * (2 * BOUND / (GRID_POINTS - 1)))
    if rate is not None:
        assert np.all(np.abs(np.diff(tape)) <= rate * STEP_S + 1e-9)


def test_some_grid_case_binds_the_box_and_the_rate():
    """The grid cases above are not all interior: the large state drives the tape to its limits."""
    tape = make(True, 10.0).solve(np.array([3.0, 2.0]), np.array([0.45])).tape[:, 0]
    assert np.isclose(np.abs(np.diff(tape)), 0.2, atol=1e-9).any()
    box_tape = make(True).solve(np.array([3.0, 2.0]), np.array([0.45])).tape[:, 0]
    assert np.isclose(np.abs(box_tape[1:]), BOUND, atol=1e-9).any()


def test_fixing_du0_at_the_free_optimum_leaves_the_tape_unchanged():
    initial_state = np.array([1.2, -0.7])
    free_tape = make(False).solve(initial_state).tape
    fixed_tape = make(True).solve(initial_state, free_tape[0]).tape
    np.testing.assert_allclose(fixed_tape, free_tape, atol=1e-7)


def test_the_free_form_moves_du0_and_the_fixed_form_does_not():
    initial_state, playing = np.array([2.0, 0.0]), np.array([0.0])
    assert abs(make(False).solve(initial_state, playing).tape[0, 0]) > 0.05
    assert make(True).solve(initial_state, playing).tape[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_policy_config_sets_the_form_and_keeps_the_framework_limits():
    policy = make_policy("mpc", {"mpc": {"fix_first_step": True}})
    assert policy.config.mpc.fix_first_step
    assert policy.config.mpc.max_offset == (0.5, 0.5, 0.4)
    assert policy.config.mpc.max_offset_rate == (4.0, 1.0, 1.0)
    assert not make_policy("mpc").config.mpc.fix_first_step
