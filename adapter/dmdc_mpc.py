"""DMDc-MPC (paper 3.3): a box-constrained finite-horizon LQR on the DMDc error model, condensed form.

Problem, with the tape ``du_0 .. du_{H-1}`` applied at ticks t, t+1, ... (``du_i`` during [t+i, t+i+1)):

    min  sum_{i=1..H} z_i^T Q z_i + sum_{i=0..H-1} du_i^T R du_i
    s.t. z_{i+1} = A z_i + B du_i,  z_0 = z_t,  |du_i| <= du_max (elementwise),
         optionally |du_i - du_{i-1}| <= rate dt, with du_{-1} the offset the robot is playing now,
         optionally du_0 = du_t, the offset the robot is playing now (the paper's form, ``fix_first_step``).

(The paper fixes ``du_0 = du_t``: the robot keeps playing the offset it has while the new tape travels,
so the MPC plans only the steps the tape can still change and accounts for the link latency. The free
form, the default of ``MpcConfig``, lets ``du_0`` move too; with zero latency, as in process, it acts
one step earlier. Fixing ``du_0`` is done through the bounds: its box rows get ``l = u = du_t``.)

(The command-change rate limit is ours too. The MLP's estimate takes a step of the operator command in
0.1 s, so right after one the error is the base controller's own lag behind the new command, and the
MPC answers it with a 0.2 s burst of du at the box bound: a command step sharper than the base
controller's. That burst's energy around 2-3 Hz sets a lightly damped payload mode (the box of water,
2.4 Hz) sloshing at 2.5 times the amplitude the base controller alone leaves (docs/experiments.md, Figure 7). So
while the command is changing (``command_change_hold_s`` after each change), du may slew only at
``command_change_offset_rate``; disturbances under a steady command keep the full rate.)

(The rate limit is ours, not the paper's: without it the box QP may answer a bad measurement with a
bang-bang tape, +du_max to -du_max within a few steps.)

(The paper sums ``du_1 .. du_H``; with ``z_1 = A z_0 + B du_0`` the input that no kept state depends on
is ``du_H``, so the consistent sum is over ``du_0 .. du_{H-1}``.)

Condensed: stacking ``Z = Phi z_0 + Gamma U`` gives ``1/2 U^T G U + (F z_0)^T U`` with
``G = Gamma^T Qbar Gamma + Rbar`` and ``F = Gamma^T Qbar Phi``. G and F depend only on (A, B, Q, R),
so they are built once per model change; a tick only changes the linear term and the bounds. The QP
goes to a persistent solver workspace (``adapter.mpc_solvers``: daqp, the framework's default, or OSQP,
the oracle, warm-started from the previous tape shifted by one step and refined on its active set); a
model change (recursive DMDc) passes the new G to the same workspace, without a new set-up.
"""

from __future__ import annotations

import numpy as np

from adapter.delay_embedding import ERROR_DIM
from adapter.dmdc import DmdcModel
from adapter.mpc_condensed import condensed_matrices, state_weight_matrix, weight_root
from adapter.mpc_config import MpcConfig, MpcResult, MpcStatus
from adapter.mpc_solvers import make_qp_solver

__all__ = ["DmdcMpc", "MpcConfig", "MpcResult", "MpcStatus", "build_dmdc_mpc"]  # the config types live in mpc_config


class DmdcMpc:
    """Condensed DMDc-MPC with a persistent QP solver (``config.solver``) and a cached unconstrained solution.

    ``compiled``: G, F and the tick's q, l, u come from numba kernels (``adapter.mpc_kernel``); False
    keeps the numpy path, their oracle.
    """

    def __init__(
        self, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, max_offset: np.ndarray, config: MpcConfig,
        compiled: bool = False,
    ) -> None:
        self.config = config
        self._kernel = self._step_kernel = None
        self.horizon = config.horizon_steps
        self.state_dim, self.input_dim = B.shape
        self._state_weight_root = np.ascontiguousarray(weight_root(np.asarray(Q, dtype=np.float64)))
        self._stacked_offset_weight = np.kron(np.eye(self.horizon), np.asarray(R, dtype=np.float64))
        self._condensed_arguments = (self._state_weight_root, self._stacked_offset_weight, self.horizon)
        self.max_offset = np.broadcast_to(np.asarray(max_offset, dtype=np.float64), (self.input_dim,)).copy()
        num_variables = self.horizon * self.input_dim
        self._stacked_bound = np.tile(self.max_offset, self.horizon)
        self._constraints, self._rate_step = self._constraint_rows(num_variables)
        self._change_step = self._command_change_step()
        self._no_rate = np.zeros(0)
        self._build_condensed(A, B)
        lower, upper = self._bounds(np.zeros(self.input_dim))
        fixed_rows = self.input_dim if config.fix_first_step else 0
        self._qp = make_qp_solver(config.solver, self._hessian, self._constraints, lower, upper,
                                  (self.horizon, self.input_dim), config, fixed_rows)
        if compiled:
            from adapter import mpc_kernel, mpc_warm_kernel  # noqa: PLC0415 - numba only for the compiled path

            self.use_kernels(mpc_kernel, mpc_warm_kernel)

    def use_kernels(self, mpc_kernel, mpc_warm_kernel) -> None:
        """Compiled kernels from now on: G, F and the tick's vectors (``adapter.mpc_kernel``), and the QP's warm
        start where the solver has one (``adapter.mpc_warm_kernel``, solver warm_daqp)."""
        self._kernel = mpc_kernel
        if hasattr(self._qp, "use_kernel"):
            self._qp.use_kernel(mpc_warm_kernel)

    def use_step_kernel(self, tick_kernel) -> None:
        """``solve_step`` as one compiled call (``adapter.tick_kernel.mpc_step``) where it can be: on the kernels
        and warm_daqp; elsewhere it stays ``solve`` and numpy."""
        if self._kernel is not None and hasattr(self._qp, "solve_fused"):
            self._step_kernel = tick_kernel

    @property
    def rate_limited(self) -> bool:
        """Whether the problem bounds the change of du between steps."""
        return self._rate_step is not None

    @property
    def _bounds_move(self) -> bool:
        """Whether the constraint bounds depend on the playing offset (rate limit or fixed du_0)."""
        return self.rate_limited or self.config.fix_first_step

    def _constraint_rows(self, num_variables: int) -> tuple[np.ndarray, np.ndarray | None]:
        """C of ``l <= C U <= u``: the box rows I, then (rate limit) the step differences; and rate dt."""
        if self.config.max_offset_rate is None:
            return np.eye(num_variables), None
        rate = self._checked_rate("max_offset_rate", self.config.max_offset_rate)
        difference = np.eye(num_variables) - np.eye(num_variables, k=-self.input_dim)  # du_i - du_{i-1}
        return np.vstack([np.eye(num_variables), difference]), rate * self.config.step_s

    def _checked_rate(self, name: str, value) -> np.ndarray:
        """A rate option as (m,) positive floats, or a ValueError naming it."""
        rate = np.asarray(value, dtype=np.float64)
        if rate.shape != (self.input_dim,) or np.any(rate <= 0.0):
            raise ValueError(f"{name} must be {self.input_dim} positive rates, got {rate.tolist()}")
        return rate

    def _command_change_step(self) -> np.ndarray | None:
        """Largest du change per step while the operator command is changing, or None when not set."""
        if self.config.command_change_offset_rate is None:
            return None
        if self.config.max_offset_rate is None:
            raise ValueError("command_change_offset_rate needs max_offset_rate (the rate rows it tightens); "
                             "set max_offset_rate too, or drop command_change_offset_rate")
        rate = self._checked_rate("command_change_offset_rate", self.config.command_change_offset_rate)
        return np.minimum(rate * self.config.step_s, self._rate_step)

    def _bounds(self, playing: np.ndarray, command_changing: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the constraint rows; the first rate rows are relative to ``playing``.

        With ``fix_first_step`` the box rows of du_0 are the equality ``du_0 = playing``; with
        ``command_changing`` (and ``command_change_offset_rate`` set) the rate rows use that rate.
        """
        lower, upper = -self._stacked_bound, self._stacked_bound.copy()
        if self.config.fix_first_step:
            lower[: self.input_dim] = upper[: self.input_dim] = playing
        if self._rate_step is None:
            return lower, upper
        step = self._change_step if command_changing and self._change_step is not None else self._rate_step
        rate = np.tile(step, self.horizon)
        start = np.zeros_like(rate)
        start[: self.input_dim] = playing
        return np.concatenate([lower, start - rate]), np.concatenate([upper, start + rate])

    def set_model(self, A: np.ndarray, B: np.ndarray) -> None:
        """Use new A, B (e.g. after a recursive DMDc update): rebuild G, F and update the solver in place."""
        if A.shape != (self.state_dim, self.state_dim) or B.shape != (self.state_dim, self.input_dim):
            raise ValueError(f"model shapes changed: A {A.shape}, B {B.shape}")
        self._build_condensed(A, B)
        self._qp.set_hessian(self._hessian)

    def condensed_in_place(self) -> tuple:
        """What the fused tick's learning kernel needs to build G and F of a new model into the MPC's own arrays:
        (L, the stacked R, H, G, F); ``took_model`` after it has."""
        return (*self._condensed_arguments, self._hessian, self._linear_map)

    def took_model(self) -> None:
        """``set_model`` for G and F the fused tick's learning kernel wrote in place (``condensed_in_place``)."""
        self._hessian_factor = None
        self._qp.set_hessian(self._hessian)

    def solve(self, initial_state: np.ndarray, playing: np.ndarray | None = None,
              command_changing: bool = False) -> MpcResult:
        """Solve from ``z_0``; a zero tape and a status flag on failure.

        ``playing`` (m,) is the offset the robot plays now (zero if None), clipped to the box: the
        rate limit starts from it, and with ``fix_first_step`` du_0 equals it.
        Otherwise it is not used. ``command_changing``: the operator command changed within
        ``command_change_hold_s``; the rate rows then use ``command_change_offset_rate`` if set.
        """
        playing = np.zeros(self.input_dim) if playing is None else np.asarray(playing, dtype=np.float64)
        if not (np.isfinite(initial_state).all() and np.isfinite(playing).all()):
            return self._zero_result(MpcStatus.INVALID_STATE, "not run", 0, 0.0)
        playing = np.minimum(np.maximum(playing, -self.max_offset), self.max_offset)  # np.clip, in fewer calls
        linear_term, lower, upper = self._qp_vectors(initial_state, playing, command_changing)
        answer = self._solve_qp(linear_term, lower, upper)
        if answer.primal is None:
            return self._zero_result(MpcStatus.SOLVER_FAILED, answer.status, answer.iterations, answer.time_s)
        tape = np.minimum(np.maximum(answer.primal.reshape(self.horizon, self.input_dim), -self.max_offset),
                          self.max_offset)
        return MpcResult(tape, MpcStatus.SOLVED, answer.status, answer.iterations, answer.time_s, answer.refined)

    def solve_step(self, initial_state: np.ndarray, totals: np.ndarray, operators: np.ndarray, offset: np.ndarray,
                   command_changing: bool = False) -> tuple[MpcResult, np.ndarray | None]:
        """``solve`` with the playing offset ``totals[-1] - operators[-1] - offset`` (the input du - du_ss), and the tape
        the robot gets: the answer + ``offset`` within the box (None unless solved). ``totals`` and ``operators`` are
        the history's executed and operator commands."""
        if self._step_kernel is None:
            result = self.solve(initial_state, totals[-1] - operators[-1] - offset, command_changing)
            if result.status != MpcStatus.SOLVED:
                return result, None
            return result, np.minimum(np.maximum(result.tape + offset, -self.max_offset), self.max_offset)
        outcome, answer, tapes = self._qp.solve_fused(self._step_kernel, self, initial_state, totals, operators,
                                                      offset, self._rate_for(command_changing))
        if answer is None:
            return self._zero_result(MpcStatus.INVALID_STATE, "not run", 0, 0.0), None
        if answer.primal is None:
            return self._zero_result(MpcStatus.SOLVER_FAILED, answer.status, answer.iterations, answer.time_s), None
        if tapes is None:  # daqp's answer
            tape = np.minimum(np.maximum(answer.primal.reshape(self.horizon, self.input_dim), -self.max_offset),
                              self.max_offset)
            tapes = tape, np.minimum(np.maximum(tape + offset, -self.max_offset), self.max_offset)
        result = MpcResult(tapes[0], MpcStatus.SOLVED, answer.status, answer.iterations, answer.time_s, answer.refined)
        return result, tapes[1]

    def _rate_for(self, command_changing: bool) -> np.ndarray:
        """This tick's largest du change per step (empty without a rate limit)."""
        if self._rate_step is None:
            return self._no_rate
        return self._change_step if command_changing and self._change_step is not None else self._rate_step

    def _qp_vectors(self, initial_state: np.ndarray, playing: np.ndarray,
                    command_changing: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tick's linear term q = F z_0 and constraint bounds (l, u)."""
        if self._kernel is None:
            return (self._linear_map @ initial_state, *self._bounds(playing, command_changing))
        rate = self._rate_for(command_changing)
        return self._kernel.qp_vectors(self._linear_map, np.ascontiguousarray(initial_state, dtype=np.float64),
                                       playing, self._stacked_bound, self.config.fix_first_step, rate, self.input_dim)

    def _solve_qp(self, linear_term: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        """The configured solver's answer (adapter.mpc_solvers.QpAnswer) for this tick's q, l, u."""
        return self._qp.solve(self._hessian, linear_term, lower, upper, self._bounds_move, self._unconstrained,
                              self._stacked_bound)

    def solve_unconstrained(self, initial_state: np.ndarray) -> np.ndarray:
        """Exact minimiser without the box limits, from the cached Cholesky factor of G, shape (H, m)."""
        return self._unconstrained(self._linear_map @ initial_state).reshape(self.horizon, self.input_dim)

    def _unconstrained(self, linear_term: np.ndarray) -> np.ndarray:
        """``-G^-1 q`` with G's Cholesky factor, computed once per model on first use."""
        import scipy.linalg.lapack  # noqa: PLC0415 - only OSQP's box refinement needs it; scipy costs 0.3 s at start

        if self._hessian_factor is None:
            factor, info = scipy.linalg.lapack.dpotrf(self._hessian, lower=0)  # LAPACK directly: 2 us, not 7
            if info != 0:
                raise np.linalg.LinAlgError(f"condensed Hessian is not positive definite (dpotrf info {info})")
            self._hessian_factor = factor
        solution, _ = scipy.linalg.lapack.dpotrs(self._hessian_factor, linear_term, lower=0)
        return -solution

    def _build_condensed(self, A: np.ndarray, B: np.ndarray) -> None:
        """Compute G and F; G's Cholesky factor follows lazily on first use."""
        build = condensed_matrices if self._kernel is None else self._kernel.condensed_matrices
        if self._kernel is not None:
            A, B = np.ascontiguousarray(A, dtype=np.float64), np.ascontiguousarray(B, dtype=np.float64)
        self._hessian, self._linear_map = build(A, B, self._state_weight_root, self._stacked_offset_weight,
                                                self.horizon)
        self._hessian_factor: np.ndarray | None = None

    def _zero_result(self, status: MpcStatus, solver_status: str, iterations: int, time_s: float) -> MpcResult:
        """A zero tape with a failure status."""
        return MpcResult(np.zeros((self.horizon, self.input_dim)), status, solver_status, iterations, time_s)


def build_dmdc_mpc(model: DmdcModel, config: MpcConfig, compiled: bool = False) -> DmdcMpc:
    """Wire a DmdcMpc for a DMDc model on a newest-first delay embedding of [omega_z, v_x, v_y] errors."""
    n_delays, remainder = divmod(model.state_dim, ERROR_DIM)
    if remainder or model.input_dim != ERROR_DIM:
        raise ValueError(f"model sizes n={model.state_dim}, m={model.input_dim} do not fit a {ERROR_DIM}-D embedding")
    state_weight = state_weight_matrix(np.asarray(config.error_weight), n_delays, config.weight_all_delays)
    offset_weight = np.diag(np.asarray(config.offset_weight, dtype=np.float64))
    return DmdcMpc(model.A, model.B, state_weight, offset_weight, np.asarray(config.max_offset), config, compiled)
