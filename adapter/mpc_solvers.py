"""QP solvers of the DMDc-MPC's condensed problem ``min 1/2 U^T G U + q^T U, l <= C U <= u``, behind one interface.

C is the box rows (the identity, one per variable) and, with a rate limit, the step-difference
rows below them; a fixed du_0 is a box row with ``l = u``. Each solver keeps one workspace for the
life of the MPC: ``set_hessian`` after a model change, ``solve`` per tick.

- ``osqp`` (the oracle, the first implementation): ADMM to 1e-6, warm-started from the previous
  tape shifted by one step, then re-solved exactly on its active set and checked against the KKT
  conditions (``adapter.mpc_active_set``). A new G costs a KKT refactorisation inside OSQP.
- ``daqp`` (dual active-set for small dense QPs): the box as daqp's simple bounds, the rate rows as
  general rows, a fixed du_0 as equality bounds; warm-started from the previous tick's active set.
  Its answer is exact on its final active set, as the refined OSQP answer is.
- ``warm_daqp``: a few primal-dual active-set steps from the last tick's active set (shifted one step),
  each solved exactly, the answer kept only when the KKT conditions certify it (compiled,
  ``adapter.mpc_warm_kernel``); daqp when they do not. The active set moves little from tick to
  tick, so most solves skip daqp's set-up of the new G.
``tests/test_adapter_qp_solvers.py`` holds every solver to a tight OSQP on recorded problems.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adapter.mpc_active_set import refine_on_box, refine_on_rows

DAQP_OPTIMAL = 1  # daqp exit flag of an optimal solution
DAQP_EQUALITY = 5  # daqp constraint sense: equality (an immutable active bound)
DAQP_INEQUALITY = 0
WARM_STEPS = 6  # active-set steps from the last tick's set before warm_daqp hands the QP to daqp


@dataclass(frozen=True, eq=False)  # holds arrays
class QpAnswer:
    """A solver's answer: the minimiser (None on failure), its status text, iterations, time, exactness."""

    primal: np.ndarray | None
    status: str
    iterations: int
    time_s: float
    refined: bool


class OsqpQp:
    """OSQP on the dense upper triangle of G, warm-started, with the active-set refinement."""

    def __init__(self, hessian: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 shape: tuple[int, int], config, fixed_rows: int = 0) -> None:
        import osqp  # noqa: PLC0415 - only when this solver is chosen
        import scipy.sparse  # noqa: PLC0415 - likewise (scipy costs 0.3 s at start)

        self._osqp, self.config, (self.horizon, self.input_dim) = osqp, config, shape
        self._constraints = constraints
        size = hessian.shape[0]
        self._upper_cols, self._upper_rows = np.tril_indices(size)  # CSC order of the upper triangle
        column_starts = np.concatenate([[0], np.cumsum(np.arange(1, size + 1))])
        pattern = scipy.sparse.csc_matrix(
            (hessian[self._upper_rows, self._upper_cols], self._upper_rows, column_starts), shape=(size, size))
        self._solver = osqp.OSQP()
        self._solver.setup(pattern, np.zeros(size), scipy.sparse.csc_matrix(constraints), lower, upper,
                           verbose=False, eps_abs=config.absolute_tolerance, eps_rel=config.relative_tolerance,
                           max_iter=config.max_iterations, polishing=config.polish, warm_starting=True)
        self._last_primal = np.zeros(size)
        self._last_dual = np.zeros(constraints.shape[0])

    def set_hessian(self, hessian: np.ndarray) -> None:
        """A new G on the same pattern (OSQP refactors its KKT matrix)."""
        self._solver.update(Px=hessian[self._upper_rows, self._upper_cols])

    def solve(self, hessian: np.ndarray, linear_term: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              bounds_move: bool, unconstrained: Callable[[np.ndarray], np.ndarray],
              box: np.ndarray) -> QpAnswer:
        """OSQP warm-started from the shifted last answer, then refined on its active set if configured."""
        if bounds_move:
            self._solver.update(q=linear_term, l=lower, u=upper)
        else:
            self._solver.update(q=linear_term)
        self._solver.warm_start(x=self._shifted(self._last_primal), y=self._shifted(self._last_dual))
        result = self._solver.solve(raise_error=False)
        info = result.info
        if info.status_val != self._osqp.SolverStatus.OSQP_SOLVED or not np.isfinite(result.x).all():
            self._last_primal[:] = 0.0
            self._last_dual[:] = 0.0
            return QpAnswer(None, info.status, info.iter, info.run_time, False)
        self._last_primal[:] = result.x
        self._last_dual[:] = result.y
        primal, refined = result.x, False
        if self.config.refine_active_set and bounds_move:
            primal, refined = refine_on_rows(hessian, self._constraints, linear_term, primal, lower, upper)
        elif self.config.refine_active_set:
            primal, refined = refine_on_box(hessian, linear_term, primal, box, unconstrained)
        return QpAnswer(primal, info.status, info.iter, info.run_time, refined)

    def _shifted(self, stacked: np.ndarray) -> np.ndarray:
        """Receding-horizon warm start: in each block of H steps drop the first step and append a zero step."""
        blocks = stacked.reshape(-1, self.horizon, self.input_dim)
        shifted = np.zeros_like(blocks)
        shifted[:, :-1] = blocks[:, 1:]
        return shifted.reshape(stacked.shape)


class DaqpQp:
    """daqp with one workspace: the box as simple bounds, rate rows as general rows, warm-started active set."""

    def __init__(self, hessian: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 shape: tuple[int, int], config, fixed_rows: int = 0) -> None:
        import daqp  # noqa: PLC0415 - only when this solver is chosen

        size = hessian.shape[0]
        self._rows = np.ascontiguousarray(constraints[size:])  # below the identity: the rate rows, if any
        self._sense = np.full(len(lower), DAQP_INEQUALITY, dtype=np.int32)
        self._sense[:fixed_rows] = DAQP_EQUALITY  # the fixed du_0's box rows
        self._model = daqp.Model()
        self._model.settings = {"iter_limit": config.max_iterations}
        exitflag, _ = self._model.setup(np.array(hessian), np.zeros(size), self._rows, np.array(upper),
                                        np.array(lower), self._sense.copy())
        if exitflag < 0:
            raise ValueError(f"daqp could not set up the DMDc-MPC's QP (exit flag {exitflag}); use solver: osqp")
        self._hessian_pending: np.ndarray | None = None

    def set_hessian(self, hessian: np.ndarray) -> None:
        """A new G, passed to daqp with the next solve's data."""
        self._hessian_pending = hessian

    def solve(self, hessian: np.ndarray, linear_term: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              bounds_move: bool, unconstrained: Callable[[np.ndarray], np.ndarray],
              box: np.ndarray) -> QpAnswer:
        """daqp from the last tick's active set; exact on its final active set."""
        pending, self._hessian_pending = self._hessian_pending, None
        if pending is not None:
            exitflag = self._model.update(H=pending, f=linear_term, bupper=upper, blower=lower)
        else:
            exitflag = self._model.update(f=linear_term, bupper=upper, blower=lower)
        if exitflag < 0:
            return QpAnswer(None, f"daqp update failed ({exitflag})", 0, 0.0, False)
        primal, _, exitflag, info = self._model.solve()
        if exitflag != DAQP_OPTIMAL or not np.isfinite(primal).all():
            self._model.update(sense=self._sense.copy())  # start the next tick from a clean active set
            return QpAnswer(None, f"daqp exit flag {exitflag}", int(info["iterations"]), info["solve_time"], False)
        return QpAnswer(primal, "solved", int(info["iterations"]), info["solve_time"], True)


class WarmActiveSetQp:
    """The last tick's active set first (compiled KKT-checked solve, adapter.mpc_warm_kernel); daqp when it fails."""

    def __init__(self, hessian: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 shape: tuple[int, int], config, fixed_rows: int = 0) -> None:
        self._kernel, self._shape = None, shape  # adapter.mpc_warm_kernel once given (use_kernel)
        self._daqp = DaqpQp(hessian, constraints, lower, upper, shape, config, fixed_rows)
        self._constraints = np.ascontiguousarray(constraints, dtype=np.float64)
        equal = constraints[:fixed_rows]  # the fixed du_0's box rows; a later row equal to one is redundant
        self._never_active = np.array([index >= fixed_rows and any(np.array_equal(row, e) for e in equal)
                                       for index, row in enumerate(constraints)], dtype=np.bool_)
        self._factor: np.ndarray | None = None
        self._sides = np.zeros(constraints.shape[0], dtype=np.int64)
        self._fused: list | None = None  # solve_fused's buffers (_fused_buffers)
        self.certified = self.fallbacks = 0  # how often the warm start held, and how often daqp ran

    def use_kernel(self, mpc_warm_kernel) -> None:
        """Warm-start with the compiled kernel (``adapter.mpc_warm_kernel``) from now on; until then daqp alone."""
        self._kernel = mpc_warm_kernel

    def set_hessian(self, hessian: np.ndarray) -> None:
        """A new G: its factor is taken at the next solve; daqp gets it only if it runs."""
        self._factor = None
        self._daqp.set_hessian(hessian)

    def solve(self, hessian: np.ndarray, linear_term: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              bounds_move: bool, unconstrained: Callable[[np.ndarray], np.ndarray],
              box: np.ndarray) -> QpAnswer:
        """The warm guesses (shifted one step, then as they were), certified by KKT; else daqp."""
        kernel, started = self._kernel, time.perf_counter()
        if kernel is None:  # no kernel (the numpy path, or still loading in the background): daqp alone
            return self._daqp.solve(hessian, linear_term, lower, upper, bounds_move, unconstrained, box)
        if self._factor is None:
            self._factor = kernel.hessian_factor(np.ascontiguousarray(hessian))
        guess = kernel.shifted_sides(self._sides, *self._shape)
        primal, certified, sides, steps = kernel.warm_solve(self._factor, linear_term, self._constraints, lower, upper,
                                                            guess, self._never_active, WARM_STEPS)
        if certified:
            self._sides, self.certified = sides, self.certified + 1
            return QpAnswer(primal, "solved", steps, time.perf_counter() - started, True)
        self.fallbacks += 1
        answer = self._daqp.solve(hessian, linear_term, lower, upper, bounds_move, unconstrained, box)
        if answer.primal is not None:
            self._sides = kernel.active_sides(self._constraints, answer.primal, lower, upper)
        return answer


    def solve_fused(self, tick_kernel, mpc, initial_state: np.ndarray, totals: np.ndarray, operators: np.ndarray,
                    offset: np.ndarray, rate: np.ndarray) -> tuple[int, QpAnswer | None, np.ndarray | None]:
        """``mpc``'s solve and the warm start in one call (``adapter.tick_kernel.mpc_step``); daqp when not certified.

        Returns the kernel's outcome, the answer (None for an invalid state) and, when certified, the tape and the
        played tape (tape + du_ss within the box) as one (2, H, m) pair.
        """
        started, buffers = time.perf_counter(), self._fused_buffers(mpc)
        factor, linear_term, lower, upper, new_sides = buffers
        outcome, steps, tapes = tick_kernel.mpc_step(
            mpc._linear_map, np.ascontiguousarray(initial_state, dtype=np.float64), totals, operators, offset,
            mpc.max_offset, mpc._stacked_bound, mpc.config.fix_first_step, rate, mpc.input_dim, mpc._hessian, factor,
            self._factor is factor, self._constraints, self._sides, self._shape[0], self._never_active, WARM_STEPS,
            linear_term, lower, upper, new_sides)
        if outcome == tick_kernel.INVALID_STATE:  # not solved: as DmdcMpc.solve, which stops before the solver
            return outcome, None, None
        self._factor = factor  # taken (or kept) in the buffer
        if outcome == tick_kernel.CERTIFIED:
            self._sides, self._fused[4], self.certified = new_sides, self._sides, self.certified + 1
            return outcome, QpAnswer(tapes[0].ravel(), "solved", steps, time.perf_counter() - started, True), tapes[1:]
        self.fallbacks += 1
        answer = self._daqp.solve(mpc._hessian, linear_term, lower, upper, mpc._bounds_move, mpc._unconstrained,
                                  mpc._stacked_bound)
        if answer.primal is not None:
            self._sides = self._kernel.active_sides(self._constraints, answer.primal, lower, upper)
        return outcome, answer, None

    def _fused_buffers(self, mpc) -> list:
        """The fused solve's arrays, kept between ticks: G's factor, q, l, u and the next sides."""
        if self._fused is None:
            rows, size = self._constraints.shape
            self._fused = [np.empty((size, size)), np.empty(size), np.empty(rows), np.empty(rows),
                           np.zeros(rows, dtype=np.int64)]
        return self._fused


SOLVERS = {"osqp": OsqpQp, "daqp": DaqpQp, "warm_daqp": WarmActiveSetQp}


def make_qp_solver(name: str, hessian: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   shape: tuple[int, int], config, fixed_rows: int = 0):
    """The named solver set up on the MPC's problem of (horizon, input size) ``shape``; a clear error for an unknown name."""
    if name not in SOLVERS:
        raise ValueError(f"unknown DMDc-MPC solver {name!r}; choose one of {', '.join(sorted(SOLVERS))}")
    return SOLVERS[name](hessian, constraints, lower, upper, shape, config, fixed_rows)
