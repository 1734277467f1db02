"""Every DMDc-MPC QP solver against a tight OSQP oracle on the problems of figure-like runs (three forms)."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.dmdc_mpc import MpcConfig
from adapter.mpc_solvers import SOLVERS
from tools.bench.adapter_qp_problems import FORMS, record_problems, replay

MIN_PROBLEMS = 500
BOUND_SCALE_FRACTION = 1e-4  # a solver's answer within this fraction of the largest |du| bound of the oracle's


@pytest.fixture(scope="module")
def recorded():
    """The recorded solves of every form (about 290 each: three 6 s runs with kicks)."""
    return record_problems()


@pytest.fixture(scope="module")
def oracle(recorded):
    """OSQP at 1e-10 with the active-set refinement, on every recorded problem."""
    return {name: replay(form, "osqp", tight=True)[0] for name, form in recorded.items()}


def test_enough_problems_of_every_form_with_active_constraints(recorded, oracle):
    assert sum(len(form.problems) for form in recorded.values()) >= MIN_PROBLEMS
    assert set(recorded) == set(FORMS)
    for name, form in recorded.items():
        answers = oracle[name]
        assert all(answer is not None for answer in answers), name
        touching = 0
        for x, (_, _, lower, upper) in zip(answers, form.problems):
            row, free = form.constraints @ x, upper > lower  # a fixed du_0 (lower = upper) does not count
            touching += bool(np.any(free & ((row >= upper - 1e-7) | (row <= lower + 1e-7))))
        print(f"{name}: {len(form.problems)} problems, {touching} with an active inequality")
        assert touching >= 5, name  # the kicks drive the MPC to its limits, so the comparison is not box-free only


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_solver_matches_the_oracle_on_every_recorded_problem(recorded, oracle, solver):
    for name, form in recorded.items():
        answers, _ = replay(form, solver)
        scale = BOUND_SCALE_FRACTION * float(np.max(form.box))
        errors = [np.max(np.abs(answer - expected)) for answer, expected in zip(answers, oracle[name])
                  if answer is not None]
        assert len(errors) == len(answers), f"{solver} failed on {len(answers) - len(errors)} {name} problems"
        print(f"{solver} on {name}: largest difference {max(errors):.2e} (allowed {scale:.1e})")
        assert max(errors) <= scale


def test_daqp_holds_a_fixed_first_step_exactly(recorded):
    form = recorded["fixed_first_step"]
    answers, _ = replay(form, "daqp")
    for answer, (_, _, lower, _) in zip(answers, form.problems):
        assert np.allclose(answer[:3], lower[:3], rtol=0, atol=1e-12)


def test_unknown_solver_is_named():
    with pytest.raises(ValueError, match="unknown DMDc-MPC solver .cvx."):
        MpcConfig(solver="cvx")


def test_warm_start_certifies_most_solves_and_daqp_takes_the_rest(recorded):
    from tools.bench.adapter_qp_problems import compiled_qp_solver, solver_config

    for name, form in recorded.items():
        first = form.problems[0]
        qp = compiled_qp_solver("warm_daqp", first[0], form.constraints, first[2], first[3], form.shape,
                            solver_config(form, "warm_daqp"), form.fixed_rows)
        for hessian, linear_term, lower, upper in form.problems:
            qp.set_hessian(hessian)
            assert qp.solve(hessian, linear_term, lower, upper, form.bounds_move, None, form.box).primal is not None
        print(f"{name}: {qp.certified} warm-started, {qp.fallbacks} by daqp")
        assert qp.certified + qp.fallbacks == len(form.problems)
        assert qp.certified > 0.6 * len(form.problems)
