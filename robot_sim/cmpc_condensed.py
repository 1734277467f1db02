"""Convex MPC (Di Carlo et al., IROS 2018) in condensed form, as Cheetah-Software solves it.

The states are eliminated, X = A_qp x0 + B_qp U with A_qp = [A; A^2; ...] and the block-Toeplitz
B_qp[i, j] = A^(i-j) B (i >= j), and only the forces of feet in contact at each step stay
variables, each with its five friction-pyramid rows. This is the optimum of the sparse problem of
`ConvexMpc` (there the swing feet are held at zero by fz <= 0) over 3 variables per stance foot
instead of 25 per step. The model is the same closed form (`cmpc.LumpedModel`); A^d B and A^d x0
come in closed form from N = A - I, N^3 = 0, B_qp is gathered from [B, AB, A^2 B, ...] through an
index map built once, and state rows of zero weight are left out of the cost, so each solve is a
few numpy calls and one dense QP. The build runs compiled (`cmpc_kernel.condensed_qp`, equal to it
to rounding); ``compiled = False`` runs the numpy build, `condensed_qp_reference`, which stays its oracle.
"""

from __future__ import annotations

import numpy as np

from robot_sim import cmpc_kernel
from robot_sim.cmpc import (INPUT_DIM, STATE_DIM, ConvexMpcConfig, LumpedModel, MpcProblem, fallback_forces,
                            yaw_rotation)
from robot_sim.cmpc_solvers import FORCE_DIM, make_solver
from robot_sim.constants import NUM_LEGS


def power_coefficients(horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(horizon + 1,) d and d (d - 1) / 2 for d = 0 ... horizon: A^d = I + d N + d (d - 1) / 2 N^2."""
    steps = np.arange(horizon + 1.0)
    return steps, 0.5 * steps * (steps - 1.0)


def powers_times(a: np.ndarray, matrix: np.ndarray, steps: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Stack A^d M for the given d, from A = I + N with N^3 = 0.

    The lumped model has A_c^3 = 0 (cmpc.py), so N = A - I = dt A_c + dt^2 A_c^2 / 2 has N^3 = 0;
    `steps` and `pairs` are d and d (d - 1) / 2 from `power_coefficients`.
    """
    n_matrix = a @ matrix - matrix
    n2_matrix = a @ n_matrix - n_matrix
    shape = (-1,) + (1,) * matrix.ndim
    return matrix + steps.reshape(shape) * n_matrix + pairs.reshape(shape) * n2_matrix


def toeplitz_index(horizon: int) -> np.ndarray:
    """(horizon*13, horizon*12) flat indices of B_qp into the stack [B, AB, ..., A^(h-1) B, 0]."""
    rows, cols = np.indices((horizon * STATE_DIM, horizon * INPUT_DIM))
    step_row, state = np.divmod(rows, STATE_DIM)
    step_col, force = np.divmod(cols, INPUT_DIM)
    lag = np.where(step_row >= step_col, step_row - step_col, horizon)  # lag h is the zero block
    return (lag * STATE_DIM + state) * INPUT_DIM + force


class CondensedConvexMpc:
    """The condensed convex MPC: a dense QP over the stance-foot forces, rebuilt every solve."""

    def __init__(self, config: ConvexMpcConfig, control_dt_s: float, compiled: bool = True):
        self.config, self.compiled = config, compiled
        self.dt = config.iterations_between_mpc * control_dt_s
        self.horizon = config.horizon
        self._model = LumpedModel(config, self.dt)
        self.reset()
        state_weights = np.tile([*config.state_weights, 0.0], self.horizon)
        self._weighted_rows = np.flatnonzero(state_weights)  # rows of zero weight do not enter the cost
        self._state_weights = state_weights[self._weighted_rows]
        self._index = toeplitz_index(self.horizon)[self._weighted_rows]
        self._blocks = np.zeros((self.horizon + 1, STATE_DIM, INPUT_DIM))  # the last block stays zero
        self._steps, self._pairs = power_coefficients(self.horizon)

    def reset(self) -> None:
        """A fresh solver (no workspace or warm start kept): the next solve is as in a new instance."""
        config = self.config
        self._solver = make_solver(config.solver, config.friction_coefficient, config.max_normal_force_n,
                                   self.horizon * NUM_LEGS, config.solver_eps, config.solver_max_iter)
        self.last_solution: np.ndarray | None = None  # stance forces of the whole horizon, step-major
        self.failures = 0

    def discrete_model(self, foot_offsets_world: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact discrete (A, B) of the lumped model over one MPC step."""
        return self._model.discrete(foot_offsets_world, yaw)

    def condensed_qp(self, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hessian, gradient and force columns (into the horizon's 12 h inputs) of the condensed QP."""
        if not self.compiled:
            return self.condensed_qp_reference(problem)
        model = self._model
        return cmpc_kernel.condensed_qp(
            model.a_constant, model.b_constant, model.inertia_inv, model.dt, yaw_rotation(problem.yaw),
            np.ascontiguousarray(problem.foot_offsets_world), np.ascontiguousarray(problem.x0, dtype=float),
            np.ascontiguousarray(problem.reference, dtype=float), np.ascontiguousarray(problem.contacts),
            self._index, self._weighted_rows, self._state_weights, self._steps, self._pairs, self.config.force_weight,
            self._blocks)

    def condensed_qp_reference(self, problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`condensed_qp` in numpy (the oracle of the compiled build)."""
        a, b = self.discrete_model(problem.foot_offsets_world, problem.yaw)
        h, steps, pairs = self.horizon, self._steps, self._pairs
        self._blocks[:h] = powers_times(a, b, steps[:h], pairs[:h])  # B, AB, ..., A^(h-1) B
        columns = np.flatnonzero(np.repeat(problem.contacts.reshape(-1), FORCE_DIM))
        prediction = self._blocks.reshape(-1)[self._index[:, columns]]  # B_qp, stance columns only
        free_response = powers_times(a, problem.x0, steps[1:], pairs[1:])  # A_qp x0: A x0, ..., A^h x0
        free_response = free_response.reshape(-1)[self._weighted_rows]
        reference = np.concatenate([problem.reference, np.zeros((h, 1))], axis=1).reshape(-1)
        weighted = self._state_weights[:, None] * prediction
        hessian = 2.0 * (prediction.T @ weighted)
        hessian.flat[::len(columns) + 1] += 2.0 * self.config.force_weight  # the diagonal
        gradient = 2.0 * weighted.T @ (free_response - reference[self._weighted_rows])
        return hessian, gradient, columns

    def solve(self, problem: MpcProblem) -> np.ndarray:
        """Solve one problem; return the first step's foot forces (4, 3), world frame, on the ground."""
        hessian, gradient, columns = self.condensed_qp(problem)
        forces = np.zeros(INPUT_DIM)
        if columns.size == 0:
            return forces.reshape(NUM_LEGS, FORCE_DIM)
        solution = self._solver.solve(hessian, gradient, columns.size // FORCE_DIM, problem.contacts.tobytes())
        if solution is None or not np.all(np.isfinite(solution)):
            self.failures += 1
            return fallback_forces(problem.contacts[0], self.config.mass_kg)
        self.last_solution = solution
        first_step = columns < INPUT_DIM
        forces[columns[first_step]] = solution[first_step]
        return forces.reshape(NUM_LEGS, FORCE_DIM)
