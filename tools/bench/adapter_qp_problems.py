"""The DMDc-MPC's QPs recorded from figure-like runs, and replayed on each solver (tests and `make bench`).

``record_problems`` runs the `mpc+finetune` policy in process on the Figure 6 scenario with its
lateral kicks brought forward (so kicks, recoveries and a learning model all fall in a few
seconds), once for each form of the problem: ``box`` (no rate limit, the paper's problem), ``rate``
(the framework's default: rate limit, command-change rate) and ``fixed_first_step`` (the paper's
du_0 = du_t, config/policies/mpc_paper_form.yaml). Every solve of the run is kept: G, q, l, u in
order (G changes every tick as the DMDc model learns). ``replay`` solves a form's sequence on a
named solver with a fresh workspace, in order, as the MPC would (warm starts included).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from adapter.dmdc_mpc import MpcConfig
from adapter.mpc_solvers import make_qp_solver

KICK_TIMES_S = (1.5, 3.0, 4.5)  # the Figure 6 kicks (4.5 N s lateral), brought forward
KICK_IMPULSE_NS = 4.5
RECORD_RUN_S = 6.0
# form -> the policy config's mpc section over the framework's defaults
FORMS: dict[str, dict] = {
    "box": {"max_offset_rate": None, "command_change_offset_rate": None},
    "rate": {},
    "fixed_first_step": {"fix_first_step": True},
}
TIGHT_TOLERANCE = 1e-10  # OSQP eps of the oracle the solvers are held to


@dataclass
class RecordedForm:
    """One form's solves in run order, with what a solver needs to be set up on them."""

    name: str
    config: MpcConfig
    constraints: np.ndarray
    shape: tuple[int, int]
    box: np.ndarray
    fixed_rows: int
    problems: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)

    @property
    def bounds_move(self) -> bool:
        """Whether the bounds change between ticks (rate rows or a fixed du_0)."""
        return self.constraints.shape[0] > self.constraints.shape[1] or self.fixed_rows > 0


def _kick_schedule() -> list[dict]:
    """The Figure 6 lateral kicks, alternating in sign, at KICK_TIMES_S."""
    return [{"time_s": t, "impulse_ns": [0.0, KICK_IMPULSE_NS * (-1) ** i, 0.0], "frame": "heading"}
            for i, t in enumerate(KICK_TIMES_S)]


def record_form(name: str, run_s: float = RECORD_RUN_S, seed: int = 0) -> RecordedForm:
    """Run the policy with form ``name`` and keep every QP its MPC solved."""
    from adapter.policy import make_policy
    from robot_sim.scenario import load_scenario
    from robot_sim.simulation import build_simulation
    from tools.pipeline.closed_loop import constant_command, run_closed_loop

    # unfused: the QP passes through DmdcMpc._solve_qp, where it is recorded (the fused tick solves the same QPs)
    policy = make_policy("mpc+finetune", {"mpc": FORMS[name], "fused": False})
    mpc = policy.mpc
    fixed = mpc.input_dim if mpc.config.fix_first_step else 0
    form = RecordedForm(name, mpc.config, mpc._constraints, (mpc.horizon, mpc.input_dim), mpc._stacked_bound, fixed)
    solve = mpc._solve_qp

    def recording(linear_term, lower, upper):
        form.problems.append((mpc._hessian.copy(), linear_term.copy(), lower.copy(), upper.copy()))
        return solve(linear_term, lower, upper)

    mpc._solve_qp = recording
    sim = build_simulation(load_scenario(overrides={"disturbances": {"impulses": _kick_schedule()}}), seed=seed)
    sim.reset()
    run_closed_loop(sim, policy, constant_command([0.0, 1.0, 0.0]), run_s)
    return form


def record_problems(run_s: float = RECORD_RUN_S, seed: int = 0) -> dict[str, RecordedForm]:
    """Every form's recorded solves."""
    return {name: record_form(name, run_s, seed) for name in FORMS}


def _unconstrained(hessian: np.ndarray):
    """``q -> -G^-1 q`` for the box refinement."""
    factor = scipy.linalg.cho_factor(hessian)
    return lambda linear_term: -scipy.linalg.cho_solve(factor, linear_term)


def solver_config(form: RecordedForm, solver: str, tight: bool = False) -> MpcConfig:
    """The form's MPC config on ``solver``; ``tight``: OSQP at TIGHT_TOLERANCE (the oracle)."""
    import dataclasses

    changes = {"solver": solver}
    if tight:
        changes.update(absolute_tolerance=TIGHT_TOLERANCE, relative_tolerance=TIGHT_TOLERANCE, max_iterations=100_000)
    return dataclasses.replace(form.config, **changes)


def compiled_qp_solver(name: str, *args):
    """``make_qp_solver`` with its compiled kernel, if it has one (warm_daqp), as the framework runs it."""
    from adapter import mpc_warm_kernel

    qp = make_qp_solver(name, *args)
    if hasattr(qp, "use_kernel"):
        qp.use_kernel(mpc_warm_kernel)
    return qp


def replay_steps(form: RecordedForm, solver: str, tight: bool = False) -> Iterator[tuple[np.ndarray | None, float]]:
    """Each problem's minimiser (None where the solver failed) and the wall time of set-hessian + solve, s, in order."""
    first = form.problems[0]
    qp = compiled_qp_solver(solver, first[0], form.constraints, first[2], first[3], form.shape,
                            solver_config(form, solver, tight), form.fixed_rows)
    for hessian, linear_term, lower, upper in form.problems:
        unconstrained = _unconstrained(hessian)
        start = time.perf_counter()
        qp.set_hessian(hessian)
        answer = qp.solve(hessian, linear_term, lower, upper, form.bounds_move, unconstrained, form.box)
        yield answer.primal, time.perf_counter() - start


def replay(form: RecordedForm, solver: str, tight: bool = False) -> tuple[list[np.ndarray | None], list[float]]:
    """Every problem's minimiser (None where the solver failed) and solve wall time, s, from a fresh workspace."""
    steps = list(replay_steps(form, solver, tight))
    return [primal for primal, _ in steps], [seconds for _, seconds in steps]
