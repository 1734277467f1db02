"""Compiled twin of the DMDc-MPC's per-model and per-tick numpy: the condensed G and F, and the QP's q, l, u.

`condensed_matrices` does what `adapter.mpc_condensed.condensed_matrices` does (the products in the
same order, to BLAS through numba's ``np.dot``; numpy may take G = Gamma^T Gamma by a symmetric
rank-k update where this takes a general product, so G agrees to rounding and is symmetrised here);
`qp_vectors` does what `DmdcMpc.solve` and `DmdcMpc._bounds` do for one tick, elementwise the same
numbers. `tests/test_adapter_compiled.py` holds both to the numpy path.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def condensed_matrices(A, B, state_weight_root, stacked_offset_weight, horizon):
    """(G, F) of ``1/2 U^T G U + (F z_0)^T U`` for the model (A, B) (mpc_condensed.condensed_matrices)."""
    state_dim, input_dim = B.shape
    rank = state_weight_root.shape[0]
    powers = np.empty((horizon + 1, rank, state_dim))  # L A^k
    powers[0] = state_weight_root
    for step in range(horizon):
        powers[step + 1] = np.dot(powers[step], A)
    impulse = np.dot(powers[:horizon].reshape(horizon * rank, state_dim), B)  # L A^k B stacked, k = 0..H-1
    gamma = np.zeros((horizon * rank, horizon * input_dim))
    for i in range(horizon):  # block (i, j) = L A^(i-j) B for j <= i
        for j in range(i + 1):
            lag = i - j
            for r in range(rank):
                for c in range(input_dim):
                    gamma[i * rank + r, j * input_dim + c] = impulse[lag * rank + r, c]
    phi = powers[1:].copy().reshape(horizon * rank, state_dim)
    gamma_t = np.ascontiguousarray(gamma.T)
    hessian = np.dot(gamma_t, gamma) + stacked_offset_weight
    size = hessian.shape[0]
    for i in range(size):  # exactly symmetric, as numpy's symmetric product gives it
        for j in range(i):
            hessian[i, j] = hessian[j, i]
    return hessian, np.dot(gamma_t, phi)


@njit(cache=True)
def qp_vectors(linear_map, initial_state, playing, stacked_bound, fix_first_step, rate_step, input_dim):
    """q = F z_0 and the constraint bounds (l, u): box rows, then rate rows about ``playing`` (DmdcMpc._bounds).

    ``rate_step`` (m,) is the largest du change per step this tick, or empty without a rate limit.
    """
    linear_term = np.dot(linear_map, initial_state)
    size = stacked_bound.size
    rows = size if rate_step.size == 0 else 2 * size
    lower, upper = np.empty(rows), np.empty(rows)
    for i in range(size):
        lower[i], upper[i] = -stacked_bound[i], stacked_bound[i]
    if fix_first_step:
        for i in range(input_dim):
            lower[i] = upper[i] = playing[i]
    if rate_step.size:
        for i in range(size):
            start = playing[i] if i < input_dim else 0.0
            step = rate_step[i % input_dim]
            lower[size + i], upper[size + i] = start - step, start + step
    return linear_term, lower, upper
