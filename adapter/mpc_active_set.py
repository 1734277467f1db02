"""Active-set refinement of the DMDc-MPC's QP: the exact solution on the constraints a solver's answer touches.

OSQP answers to its tolerance; re-solving the equality-constrained problem on its active set gives the
exact minimiser when the active set is right, which the KKT checks here confirm (our own polish, silent).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

ACTIVE_BOUND_TOLERANCE = 1e-5  # an offset within this fraction of its bound counts as at the bound
GRADIENT_SIGN_TOLERANCE = 1e-9  # slack (relative to 1 + |q|) on the KKT sign of an active bound


def refine_on_box(hessian: np.ndarray, linear_term: np.ndarray, primal: np.ndarray, bound: np.ndarray,
                  unconstrained: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, bool]:
    """Exact solution of ``min 1/2 U^T G U + q^T U, |U| <= bound`` on the active set of ``primal``.

    Returns it if it passes the KKT checks, else ``primal``; ``unconstrained(q)`` is ``-G^-1 q``.
    """
    upper = primal >= bound * (1.0 - ACTIVE_BOUND_TOLERANCE)
    lower = primal <= -bound * (1.0 - ACTIVE_BOUND_TOLERANCE)
    active = upper | lower
    if not active.any():
        free_solution = unconstrained(linear_term)
        inside = np.all(np.abs(free_solution) <= bound)
        return (free_solution, True) if inside else (primal, False)
    free = ~active
    refined = np.where(upper, bound, -bound)
    if free.any():
        coupling = hessian[np.ix_(free, active)] @ refined[active]
        refined[free] = np.linalg.solve(hessian[np.ix_(free, free)], -(linear_term[free] + coupling))
    gradient = hessian @ refined + linear_term
    slack = GRADIENT_SIGN_TOLERANCE * (1.0 + np.max(np.abs(linear_term)))
    consistent = (
        np.all(np.abs(refined[free]) <= bound[free])
        and np.all(gradient[upper] <= slack)
        and np.all(gradient[lower] >= -slack)
    )
    return (refined, True) if consistent else (primal, False)


def refine_on_rows(hessian: np.ndarray, constraints: np.ndarray, linear_term: np.ndarray, primal: np.ndarray,
                   lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, bool]:
    """Exact solution on the active rows of ``l <= C U <= u`` (box and rate) at ``primal`` if it passes KKT checks.

    An equality row (``l = u``, the fixed du_0) is always active and its multiplier may have either sign.
    """
    rows, width = constraints @ primal, upper - lower
    equality = width <= 0.0
    at_upper = ~equality & (rows >= upper - ACTIVE_BOUND_TOLERANCE * width)
    at_lower = ~equality & ~at_upper & (rows <= lower + ACTIVE_BOUND_TOLERANCE * width)
    active = at_upper | at_lower | equality
    active_rows = constraints[active]
    size, count = len(primal), int(active.sum())
    kkt = np.zeros((size + count, size + count))
    kkt[:size, :size], kkt[:size, size:], kkt[size:, :size] = hessian, active_rows.T, active_rows
    right = np.concatenate([-linear_term, np.where(at_upper, upper, lower)[active]])
    try:
        solution = np.linalg.solve(kkt, right)
    except np.linalg.LinAlgError:  # dependent active rows (a box and a rate row on the same du_0)
        return primal, False
    refined, multipliers = solution[:size], solution[size:]
    slack = GRADIENT_SIGN_TOLERANCE * (1.0 + np.max(np.abs(linear_term)))
    feasible = np.all(constraints @ refined <= upper + slack) and np.all(
        constraints @ refined >= lower - slack)
    signs = np.all(multipliers[at_upper[active]] >= -slack) and np.all(multipliers[at_lower[active]] <= slack)
    return (refined, True) if feasible and signs else (primal, False)

