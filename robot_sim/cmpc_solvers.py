"""Dense QP solvers for the condensed convex MPC, behind one small interface.

Every solver gets min 0.5 f'Hf + g'f over the stacked stance-foot forces f (3 per foot) subject to
the friction pyramid of each foot, mu fz - |fx| >= 0, mu fz - |fy| >= 0, 0 <= fz <= fmax, and
returns f or None when it fails. `key` names the contact table: the constraint set is the same
for the same table, so solvers that keep a workspace keep one per table.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

FORCE_DIM = 3  # fx, fy, fz per stance foot
PYRAMID_ROWS = 5  # mu fz - fx, mu fz + fx, mu fz - fy, mu fz + fy, fz
DAQP_OPTIMAL = 1  # daqp exit flag of an optimal solution
MAX_WORKSPACES = 64  # contact tables kept by a caching solver before it starts over


def pyramid_rows(mu: float) -> np.ndarray:
    """(5, 3) rows of the friction pyramid of one foot, in the order of PYRAMID_ROWS."""
    return np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0]])


def pyramid_bounds(max_normal_force_n: float) -> tuple[np.ndarray, np.ndarray]:
    """(5,) lower and upper bounds of the pyramid rows of one foot."""
    lower = np.zeros(PYRAMID_ROWS)
    upper = np.array([np.inf, np.inf, np.inf, np.inf, max_normal_force_n])
    return lower, upper


class _Pyramids:
    """Block-diagonal pyramid rows and bounds for any number of stance feet, built once."""

    def __init__(self, mu: float, max_normal_force_n: float, max_feet: int):
        self.rows = np.kron(np.eye(max_feet), pyramid_rows(mu))
        lower, upper = pyramid_bounds(max_normal_force_n)
        self.lower, self.upper = np.tile(lower, max_feet), np.tile(upper, max_feet)

    def dense(self, n_feet: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows (5n, 3n), lower and upper bounds for n feet."""
        m, n = PYRAMID_ROWS * n_feet, FORCE_DIM * n_feet
        return self.rows[:m, :n], self.lower[:m], self.upper[:m]


class DaqpSolver:
    """daqp (dual active-set, for small dense MPC problems): the pyramid as two-sided rows."""

    def __init__(self, mu: float, max_normal_force_n: float, max_feet: int, eps: float, max_iter: int):
        import daqp  # noqa: PLC0415 - optional solver, imported only when chosen

        self._daqp, self._pyramids = daqp, _Pyramids(mu, max_normal_force_n, max_feet)
        self._max_iter = max_iter
        self._sense = np.zeros(PYRAMID_ROWS * max_feet, dtype=np.int32)

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, n_feet: int, key: bytes) -> np.ndarray | None:
        """Minimiser, or None if daqp does not report an optimum."""
        rows, lower, upper = self._pyramids.dense(n_feet)
        sense = self._sense[:len(lower)].copy()
        x, _, exitflag, _ = self._daqp.solve(hessian, gradient, rows, upper, lower, sense, iter_limit=self._max_iter)
        return x if exitflag == DAQP_OPTIMAL else None


class QuadprogSolver:
    """quadprog (Goldfarb-Idnani dual active-set): the pyramid as one-sided rows C'f >= b."""

    def __init__(self, mu: float, max_normal_force_n: float, max_feet: int, eps: float, max_iter: int):
        import quadprog  # noqa: PLC0415 - optional solver, imported only when chosen

        self._quadprog = quadprog
        one_foot = np.vstack([pyramid_rows(mu), [0.0, 0.0, -1.0]])  # the last row: fmax - fz >= 0
        self._columns = np.kron(np.eye(max_feet), one_foot).T
        self._bounds = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, -max_normal_force_n], max_feet)

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, n_feet: int, key: bytes) -> np.ndarray | None:
        """Minimiser, or None if quadprog raises (infeasible or not positive definite)."""
        n, m = FORCE_DIM * n_feet, (PYRAMID_ROWS + 1) * n_feet
        try:
            return self._quadprog.solve_qp(hessian, -gradient, self._columns[:n, :m], self._bounds[:m])[0]
        except ValueError:
            return None


class OsqpSolver:
    """OSQP on the condensed problem: one workspace per contact table, Hessian values updated, warm-started."""

    def __init__(self, mu: float, max_normal_force_n: float, max_feet: int, eps: float, max_iter: int):
        import osqp  # noqa: PLC0415 - kept local like the other solvers

        self._osqp, self._pyramids = osqp, _Pyramids(mu, max_normal_force_n, max_feet)
        self._settings = dict(eps_abs=eps, eps_rel=eps, max_iter=max_iter, warm_starting=True, polishing=False,
                              verbose=False, adaptive_rho=True, check_termination=10)
        self._workspaces: dict[bytes, tuple] = {}

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, n_feet: int, key: bytes) -> np.ndarray | None:
        """Minimiser, or None if OSQP does not report solved."""
        workspace = self._workspaces.get(key)
        if workspace is None:
            workspace = self._new_workspace(hessian, gradient, n_feet, key)
        solver, upper_rows, upper_cols = workspace
        solver.update(Px=hessian[upper_rows, upper_cols], q=gradient)
        result = solver.solve(raise_error=False)
        solved = (self._osqp.SolverStatus.OSQP_SOLVED, self._osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        return result.x if result.info.status_val in solved else None

    def _new_workspace(self, hessian: np.ndarray, gradient: np.ndarray, n_feet: int, key: bytes) -> tuple:
        """Set OSQP up for one contact table: dense upper-triangular P (explicit entries), fixed rows."""
        if len(self._workspaces) >= MAX_WORKSPACES:
            self._workspaces.clear()
        n = len(gradient)
        upper_cols, upper_rows = np.tril_indices(n)  # column-major order of the upper triangle
        p = sparse.csc_matrix((hessian[upper_rows, upper_cols], (upper_rows, upper_cols)), shape=(n, n))
        rows, lower, upper = self._pyramids.dense(n_feet)
        solver = self._osqp.OSQP()
        solver.setup(P=p, q=gradient, A=sparse.csc_matrix(rows), l=lower, u=upper, **self._settings)
        self._workspaces[key] = (solver, upper_rows, upper_cols)
        return self._workspaces[key]


SOLVERS = {"daqp": DaqpSolver, "quadprog": QuadprogSolver, "osqp": OsqpSolver}


def make_solver(name: str, mu: float, max_normal_force_n: float, max_feet: int, eps: float, max_iter: int):
    """The named dense QP solver; a clear error for an unknown name."""
    if name not in SOLVERS:
        raise ValueError(f"unknown convex MPC solver {name!r}; choose one of {', '.join(sorted(SOLVERS))}")
    return SOLVERS[name](mu, max_normal_force_n, max_feet, eps, max_iter)
