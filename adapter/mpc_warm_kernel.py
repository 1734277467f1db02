"""Compiled warm-start of the DMDc-MPC's QP: the exact minimiser on a guessed active set, kept only if KKT certifies it.

For ``min 1/2 U^T G U + q^T U, l <= C U <= u`` with G positive definite, a point that satisfies the
KKT conditions is the minimiser. `solve_on_active_set` takes a guess of the active rows (the last
tick's, shifted one step along the horizon, or as they were), solves the equality-constrained
problem on them from G's Cholesky factor, and checks primal feasibility of every row and the sign
of every multiplier. Rows with ``l = u`` (a fixed du_0) are always active, their multipliers free.
When the check fails (the active set changed) the caller runs a full solver (daqp). This is the
refinement OSQP's answers get (``adapter.mpc_active_set``), started from the last answer instead
of from a solver's, and compiled.
"""

from __future__ import annotations

import numpy as np
from numba import njit

AT_LOWER, FREE, AT_UPPER = -1, 0, 1  # a row's side in an active-set guess
FEASIBILITY_TOLERANCE = 1e-9  # slack on l <= C U <= u, relative to 1 + |bound|
SIGN_TOLERANCE = 1e-9  # slack on a multiplier's sign, relative to 1 + max |q|


@njit(cache=True)
def _cholesky(matrix):
    """Lower Cholesky factor and whether ``matrix`` was numerically positive definite."""
    size = matrix.shape[0]
    factor = np.zeros((size, size))
    for j in range(size):
        total = matrix[j, j]
        for k in range(j):
            total -= factor[j, k] * factor[j, k]
        if not total > 1e-14 * max(1.0, abs(matrix[j, j])):
            return factor, False
        factor[j, j] = np.sqrt(total)
        for i in range(j + 1, size):
            total = matrix[i, j]
            for k in range(j):
                total -= factor[i, k] * factor[j, k]
            factor[i, j] = total / factor[j, j]
    return factor, True


@njit(cache=True)
def _solve_factored(factor, right):
    """``(L L^T)^-1 right`` for a lower factor L and an (n, k) right-hand side, by two triangular sweeps."""
    size, columns = right.shape
    result = right.copy()
    for c in range(columns):
        for i in range(size):  # L y = b
            total = result[i, c]
            for j in range(i):
                total -= factor[i, j] * result[j, c]
            result[i, c] = total / factor[i, i]
        for i in range(size - 1, -1, -1):  # L^T x = y
            total = result[i, c]
            for j in range(i + 1, size):
                total -= factor[j, i] * result[j, c]
            result[i, c] = total / factor[i, i]
    return result


@njit(cache=True)
def hessian_factor(hessian):
    """G's lower Cholesky factor by LAPACK (G is positive definite: Rbar > 0)."""
    return np.linalg.cholesky(hessian)


@njit(cache=True)
def solve_on_active_set(factor, linear_term, constraints, lower, upper, guess):
    """(U, certified, sides, multipliers): the minimiser with the guessed rows active, whether KKT holds."""
    rows, size = constraints.shape
    sides = guess.copy()
    for row in range(rows):
        if upper[row] <= lower[row]:
            sides[row] = AT_UPPER  # an equality: always active
    active = np.flatnonzero(sides != FREE)
    unconstrained = -_solve_factored(factor, linear_term.reshape(-1, 1)).ravel()
    primal, multipliers = unconstrained, np.zeros(rows)
    if active.size:
        matrix = np.ascontiguousarray(constraints[active])
        target = np.where(sides[active] == AT_UPPER, upper[active], lower[active])
        spread = _solve_factored(factor, np.ascontiguousarray(matrix.T))  # G^-1 C_W^T
        schur, ok = _cholesky(np.dot(matrix, spread))
        if not ok:  # dependent active rows
            return unconstrained, False, sides, multipliers
        active_multipliers = _solve_factored(schur, (np.dot(matrix, unconstrained) - target).reshape(-1, 1)).ravel()
        primal = unconstrained - np.dot(spread, active_multipliers)
        multipliers[active] = active_multipliers
    values = np.dot(constraints, primal)
    certified = True
    sign_slack = SIGN_TOLERANCE * (1.0 + np.max(np.abs(linear_term)))
    for row in range(rows):
        slack = FEASIBILITY_TOLERANCE * (1.0 + max(abs(lower[row]), abs(upper[row])))
        if values[row] > upper[row] + slack or values[row] < lower[row] - slack:
            certified = False
        if upper[row] > lower[row] and ((sides[row] == AT_UPPER and multipliers[row] < -sign_slack)
                                        or (sides[row] == AT_LOWER and multipliers[row] > sign_slack)):
            certified = False
    return primal, certified, sides, multipliers


@njit(cache=True)
def warm_solve(factor, linear_term, constraints, lower, upper, guess, never_active, max_iterations):
    """(U, certified, sides, iterations): primal-dual active-set steps from ``guess``, at most ``max_iterations``.

    Each step solves on the guess; a violated row joins it on the violated side, an active row whose
    multiplier has the wrong sign leaves it. Rows flagged ``never_active`` (copies of an equality row:
    the rate row of a fixed du_0) stay out. Only a KKT-certified answer is returned as certified.
    """
    sides = guess.copy()
    for row in range(sides.size):
        if never_active[row]:
            sides[row] = FREE
    for iteration in range(max_iterations):
        primal, certified, sides, multipliers = solve_on_active_set(factor, linear_term, constraints, lower, upper,
                                                                    sides)
        if certified:
            return primal, True, sides, iteration + 1
        values, changed = np.dot(constraints, primal), False
        for row in range(sides.size):
            side = sides[row]
            if values[row] > upper[row]:
                side = AT_UPPER
            elif values[row] < lower[row]:
                side = AT_LOWER
            elif (sides[row] == AT_UPPER and multipliers[row] < 0.0) or (sides[row] == AT_LOWER
                                                                          and multipliers[row] > 0.0):
                side = FREE
            if never_active[row]:
                side = FREE
            changed |= side != sides[row]
            sides[row] = side
        if not changed:
            break
    return primal, False, sides, max_iterations


@njit(cache=True)
def active_sides(constraints, primal, lower, upper):
    """Each row's side at ``primal``: at its upper or lower bound (within FEASIBILITY_TOLERANCE), or free."""
    values = np.dot(constraints, primal)
    sides = np.zeros(values.size, dtype=np.int64)
    for row in range(values.size):
        slack = FEASIBILITY_TOLERANCE * (1.0 + max(abs(lower[row]), abs(upper[row])))
        if values[row] >= upper[row] - slack:
            sides[row] = AT_UPPER
        elif values[row] <= lower[row] + slack:
            sides[row] = AT_LOWER
    return sides


@njit(cache=True)
def shifted_sides(sides, horizon, input_dim):
    """A guess for the next tick: in each block of rows (box, rate) drop the first step and free the last."""
    out = np.zeros_like(sides)
    steps = horizon * input_dim
    for start in range(0, sides.size, steps):
        for i in range(steps - input_dim):
            out[start + i] = sides[start + i + input_dim]
    return out
