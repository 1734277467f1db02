"""The DMDc-MPC's configuration, solve status and result (adapter.dmdc_mpc, where the problem is described)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from common.timing import ADAPTER_PERIOD_S


class MpcStatus(str, enum.Enum):
    """Outcome of one DMDc-MPC solve."""

    SOLVED = "solved"
    SOLVER_FAILED = "solver_failed"  # the QP solver did not report an optimum; the tape is zero
    INVALID_STATE = "invalid_state"  # z_0 was not finite; the tape is zero


@dataclass(frozen=True)
class MpcConfig:
    """Weights, horizon, bounds and solver tolerances of the DMDc-MPC."""

    horizon_steps: int = 10  # H_mpc, tape length in adapter steps
    step_s: float = ADAPTER_PERIOD_S  # duration of one step (the 50 Hz adapter period), s
    error_weight: tuple[float, float, float] = (1.0, 1.0, 1.0)  # Q diagonal on e: 1/(rad/s)^2, 1/(m/s)^2, 1/(m/s)^2
    weight_all_delays: bool = False  # False: Q weighs only the newest error block of z (each e counted once)
    offset_weight: tuple[float, float, float] = (0.1, 0.1, 0.1)  # R diagonal: 1/(rad/s)^2, 1/(m/s)^2, 1/(m/s)^2
    max_offset: tuple[float, float, float] = (0.5, 0.5, 0.5)  # |du| bound: rad/s, m/s, m/s
    # |du_i - du_{i-1}| / step_s bound: rad/s^2, m/s^2, m/s^2; None: no rate limit (the paper's problem)
    max_offset_rate: tuple[float, float, float] | None = None
    # the rate limit while the operator command is changing (``solve(..., command_changing=True)``), same units;
    # None: max_offset_rate throughout. Needs max_offset_rate.
    command_change_offset_rate: tuple[float, float, float] | None = None
    command_change_hold_s: float = 1.0  # s after the operator command last changed that it counts as changing
    fix_first_step: bool = False  # True: du_0 = the offset playing now (the paper's constraint du_0 = du_t)
    absolute_tolerance: float = 1e-6  # OSQP eps_abs
    relative_tolerance: float = 1e-6  # OSQP eps_rel
    max_iterations: int = 4000  # OSQP max_iter
    polish: bool = False  # OSQP polishing; off: osqp 1.1.3 prints "Polishing not needed" to stdout even when quiet
    refine_active_set: bool = True  # re-solve exactly on OSQP's active set (our own polish, silent)
    solver: str = "osqp"  # QP solver (adapter.mpc_solvers): "osqp", the oracle, "daqp" or "warm_daqp"

    def __post_init__(self) -> None:
        if self.solver not in ("osqp", "daqp", "warm_daqp"):
            raise ValueError(f"unknown DMDc-MPC solver '{self.solver}': use 'warm_daqp', 'daqp' or 'osqp'")


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class MpcResult:
    """A control tape (H, m) with the solve's status."""

    tape: np.ndarray
    status: MpcStatus
    solver_status: str
    iterations: int
    solve_time_s: float
    refined: bool = False  # True when the tape is the exact solution on the detected active set
