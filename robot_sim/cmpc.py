"""Convex MPC of the ground reaction forces (Di Carlo et al., IROS 2018), solved sparse with OSQP.

State x = [roll, pitch, yaw, p (3), omega_world (3), v_world (3), g] (13), input the four
world-frame foot forces (12). The lumped single-rigid-body model uses the yaw-only rotation, so
the discrete model over one MPC step is exact in closed form: A_c is nilpotent (A_c^3 = 0) and
A_c^2 B_c = 0. The QP over states and inputs is built once; each solve writes the new model
entries, bounds and linear cost into it through precomputed index maps, and OSQP warm-starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
from scipy import sparse

from robot_sim.constants import GRAVITY_MPS2, NUM_LEGS

STATE_DIM = 13
INPUT_DIM = 3 * NUM_LEGS
ROWS_PER_FOOT = 5
UNBOUNDED = np.inf
# State indices.
RPY, POS, OMEGA, VEL, GRAV = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), 12


@dataclass(frozen=True)
class ConvexMpcConfig:
    """Published Mini Cheetah convex MPC settings."""

    horizon: int = 10  # steps
    iterations_between_mpc: int = 13  # control ticks per MPC step
    mass_kg: float = 9.0
    inertia_body_kgm2: tuple[float, float, float] = (0.07, 0.26, 0.242)
    # roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz
    state_weights: tuple[float, ...] = (0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
    force_weight: float = 4e-5
    friction_coefficient: float = 0.4
    max_normal_force_n: float = 120.0
    solver_eps: float = 2e-6  # OSQP abs. and rel. tolerance: forces within 0.5 N of a tight solve (tests/test_cmpc.py)
    solver_max_iter: int = 4000
    solver: str = "daqp"  # QP solver of CondensedConvexMpc (cmpc_solvers.SOLVERS); ConvexMpc is always sparse OSQP
    formulation: str = "condensed"  # "condensed" (CondensedConvexMpc) or "sparse" (ConvexMpc, the reference)


@dataclass(frozen=True)
class MpcProblem:
    """One convex MPC problem: everything a solve needs, so problems can be recorded and replayed."""

    x0: np.ndarray  # (13,)
    reference: np.ndarray  # (horizon, 12)
    foot_offsets_world: np.ndarray  # (4, 3) foot minus CoM, world frame
    yaw: float
    contacts: np.ndarray  # (horizon, 4) bool


def _skew_columns(vectors: np.ndarray) -> np.ndarray:
    """(3, 3n) cross-product matrices of n 3-vectors, side by side."""
    rows = [[], [], []]
    for x, y, z in vectors.tolist():
        rows[0] += [0.0, -z, y]
        rows[1] += [z, 0.0, -x]
        rows[2] += [-y, x, 0.0]
    return np.array(rows)


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation about world z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _a_pattern() -> np.ndarray:
    """Mask of entries of the discrete A that can be non-zero."""
    mask = np.eye(STATE_DIM, dtype=bool)
    mask[RPY, OMEGA] = True
    mask[POS, VEL] = np.eye(3, dtype=bool)
    mask[5, GRAV] = mask[11, GRAV] = True
    return mask


def _b_pattern() -> np.ndarray:
    """Mask of entries of the discrete B that can be non-zero."""
    mask = np.zeros((STATE_DIM, INPUT_DIM), dtype=bool)
    mask[RPY, :] = mask[OMEGA, :] = True
    mask[POS, :] = mask[VEL, :] = np.tile(np.eye(3, dtype=bool), NUM_LEGS)
    return mask


class LumpedModel:
    """The exact discrete model of the lumped single rigid body over one MPC step."""

    def __init__(self, config: ConvexMpcConfig, dt_s: float):
        self.dt, self._mass_kg = dt_s, config.mass_kg
        self.inertia_inv = np.diag(1.0 / np.array(config.inertia_body_kgm2))
        self.a_constant, self.b_constant = self._constant_parts()  # read by cmpc_kernel too

    def discrete(self, foot_offsets_world: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact discrete (A, B) for these foot offsets (world frame, foot minus CoM) and yaw."""
        dt = self.dt
        r_yaw = yaw_rotation(yaw)
        inertia_world_inv = r_yaw @ self.inertia_inv @ r_yaw.T
        a = self.a_constant.copy()
        a[RPY, OMEGA] = dt * r_yaw.T
        b = self.b_constant.copy()  # force to linear momentum: the same for every yaw and foot
        angular = inertia_world_inv @ _skew_columns(foot_offsets_world)  # (3, 12), per leg I^-1 [r]x
        b[OMEGA] = dt * angular
        b[RPY] = 0.5 * dt * dt * r_yaw.T @ angular
        return a, b

    def _constant_parts(self) -> tuple[np.ndarray, np.ndarray]:
        """The entries of the discrete (A, B) that depend on neither the yaw nor the feet."""
        dt, m = self.dt, self._mass_kg
        a = np.eye(STATE_DIM)
        a[POS, VEL] = dt * np.eye(3)
        a[5, GRAV] = 0.5 * dt * dt
        a[11, GRAV] = dt
        b = np.zeros((STATE_DIM, INPUT_DIM))
        b[VEL] = np.tile(dt / m * np.eye(3), NUM_LEGS)
        b[POS] = np.tile(0.5 * dt * dt / m * np.eye(3), NUM_LEGS)
        return a, b


def fallback_forces(contacts_now: np.ndarray, mass_kg: float) -> np.ndarray:
    """Weight shared equally by the feet in contact now, used when a solver fails."""
    contact = contacts_now.astype(float)
    forces = np.zeros((NUM_LEGS, 3))
    if contact.sum() > 0:
        forces[:, 2] = contact * mass_kg * GRAVITY_MPS2 / contact.sum()
    return forces


class ConvexMpc:
    """The convex MPC QP, built once and updated in place every solve."""

    def __init__(self, config: ConvexMpcConfig, control_dt_s: float):
        self.config = config
        self.dt = config.iterations_between_mpc * control_dt_s
        self.horizon = config.horizon
        self._model = LumpedModel(config, self.dt)
        self._a_mask, self._b_mask = _a_pattern(), _b_pattern()
        self._build_structure()
        self.last_solution: np.ndarray | None = None
        self.failures = 0

    # ---- structure, built once -------------------------------------------------------------
    def _x_col(self, step: int) -> int:
        """Column of state x_{step} (step >= 1)."""
        return (step - 1) * STATE_DIM

    def _u_col(self, step: int) -> int:
        """Column of input u_{step} (step >= 0)."""
        return self.horizon * STATE_DIM + step * INPUT_DIM

    def _build_structure(self) -> None:
        """Sparsity of the constraint matrix with slots into a value vector; cost; OSQP set-up."""
        h, mu = self.horizon, self.config.friction_coefficient
        a_rows, a_cols = np.nonzero(self._a_mask)
        b_rows, b_cols = np.nonzero(self._b_mask)
        n_a, n_b = len(a_rows), len(b_rows)
        rows, cols, slots, constants = [], [], [], [1.0, mu, -1.0]  # constant slots 0, 1, 2
        slot_one, slot_mu, slot_minus_one = 0, 1, 2
        slot_a0, slot_b0 = len(constants), len(constants) + n_a
        for k in range(h):
            row0 = k * STATE_DIM
            rows += list(range(row0, row0 + STATE_DIM))
            cols += list(range(self._x_col(k + 1), self._x_col(k + 1) + STATE_DIM))
            slots += [slot_one] * STATE_DIM
            if k > 0:
                rows += list(row0 + a_rows); cols += list(self._x_col(k) + a_cols)
                slots += list(range(slot_a0, slot_a0 + n_a))
            rows += list(row0 + b_rows); cols += list(self._u_col(k) + b_cols)
            slots += list(range(slot_b0, slot_b0 + n_b))
        friction_row0 = h * STATE_DIM
        # Per foot: mu fz - fx >= 0, mu fz + fx >= 0, same for y, 0 <= fz <= fmax.
        pattern = [((0, slot_minus_one), (2, slot_mu)), ((0, slot_one), (2, slot_mu)),
                   ((1, slot_minus_one), (2, slot_mu)), ((1, slot_one), (2, slot_mu)), ((2, slot_one),)]
        for k in range(h):
            for leg in range(NUM_LEGS):
                row = friction_row0 + (k * NUM_LEGS + leg) * ROWS_PER_FOOT
                for offset, entries in enumerate(pattern):
                    for axis, slot in entries:
                        rows.append(row + offset); cols.append(self._u_col(k) + 3 * leg + axis); slots.append(slot)
        n_rows = friction_row0 + h * NUM_LEGS * ROWS_PER_FOOT
        n_vars = h * (STATE_DIM + INPUT_DIM)
        order = sparse.csc_matrix(
            (np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=(n_rows, n_vars))
        self._data_slots = np.asarray(slots)[order.data.astype(int) - 1]
        self._values = np.zeros(len(constants) + n_a + n_b)
        self._values[:len(constants)] = constants
        self._slot_a = slice(slot_a0, slot_a0 + n_a)
        self._slot_b = slice(slot_b0, slot_b0 + n_b)
        self._constraint = sparse.csc_matrix(
            (self._values[self._data_slots], order.indices, order.indptr), shape=(n_rows, n_vars))
        self._lower = np.zeros(n_rows)
        self._upper = np.zeros(n_rows)
        self._upper[friction_row0:] = UNBOUNDED
        self._fz_rows = friction_row0 + np.arange(h * NUM_LEGS) * ROWS_PER_FOOT + 4
        self._n_dyn = friction_row0
        weights = np.array([*self.config.state_weights, 0.0])
        self._state_weights = np.tile(weights, h)
        cost_diag = np.concatenate([2.0 * self._state_weights, np.full(h * INPUT_DIM, 2.0 * self.config.force_weight)])
        self._linear = np.zeros(n_vars)
        self._solver = osqp.OSQP()
        self._solver.setup(
            P=sparse.triu(sparse.diags(cost_diag), format="csc"), q=self._linear, A=self._constraint,
            l=self._lower, u=self._upper, eps_abs=self.config.solver_eps, eps_rel=self.config.solver_eps,
            max_iter=self.config.solver_max_iter, warm_starting=True, polishing=False, verbose=False,
            adaptive_rho=True, check_termination=10,
        )

    def reset(self) -> None:
        """Forget the warm start and the adaptive step size: the next solve is as in a new instance."""
        self._build_structure()
        self.last_solution = None
        self.failures = 0

    # ---- per solve -------------------------------------------------------------------------
    def discrete_model(self, foot_offsets_world: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact discrete (A, B) of the lumped model over one MPC step."""
        return self._model.discrete(foot_offsets_world, yaw)

    def solve(self, problem: MpcProblem) -> np.ndarray:
        """Solve one problem; return the first step's foot forces (4, 3), world frame, on the ground."""
        a, b = self.discrete_model(problem.foot_offsets_world, problem.yaw)
        self._values[self._slot_a] = -a[self._a_mask]
        self._values[self._slot_b] = -b[self._b_mask]
        self._lower[:STATE_DIM] = self._upper[:STATE_DIM] = a @ problem.x0
        fz_max = problem.contacts.reshape(-1) * self.config.max_normal_force_n
        self._upper[self._fz_rows] = fz_max
        reference = np.concatenate([problem.reference, np.zeros((self.horizon, 1))], axis=1).reshape(-1)
        self._linear[:self._n_dyn] = -2.0 * self._state_weights * reference
        self._solver.update(q=self._linear, l=self._lower, u=self._upper, Ax=self._values[self._data_slots])
        result = self._solver.solve(raise_error=False)
        if result.info.status_val not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            self.failures += 1
            return self._fallback_forces(problem)
        self.last_solution = result.x
        start = self._u_col(0)
        return result.x[start:start + INPUT_DIM].reshape(NUM_LEGS, 3).copy()

    def _fallback_forces(self, problem: MpcProblem) -> np.ndarray:
        """Weight shared equally by the feet in contact, used when the solver fails."""
        return fallback_forces(problem.contacts[0], self.config.mass_kg)
