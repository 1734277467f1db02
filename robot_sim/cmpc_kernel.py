"""Compiled twin of the condensed convex MPC's QP build: one call instead of some forty numpy calls.

`condensed_qp` does what `cmpc.LumpedModel.discrete` and `CondensedConvexMpc.condensed_qp_reference`
do, in the same order of operations: the matrix products go to the same BLAS routines (numba's
``np.dot`` calls dgemm and dgemv, with the operands in the same layouts as numpy's ``@``) and the
elementwise parts are loops without fused multiply-adds. The model and the Hessian come out equal
to the last bit; the gradient, a dgemv, to rounding only, because BLAS's dgemv sums in an order
that follows its operands' alignment, and numpy's own result changes in the last bit with where
malloc puts them (``tests/test_cmpc_condensed.py`` holds the two builds to 1e-12 on recorded
problems). The yaw rotation comes in from the caller, so sine and cosine are numpy's as before.
It matters most in the real-time loop: between 2 ms ticks the caches go cold, and there each numpy
call costs several microseconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

STATE_DIM, INPUT_DIM, FORCE_DIM = 13, 12, 3
# State rows of the lumped model (cmpc.py): roll-pitch-yaw, angular velocity.
RPY0, OMEGA0 = 0, 6


@njit(cache=True)
def _skew_columns(vectors):
    """(3, 3n) cross-product matrices of n 3-vectors, side by side (cmpc._skew_columns)."""
    n = vectors.shape[0]
    out = np.zeros((3, 3 * n))
    for leg in range(n):
        x, y, z = vectors[leg, 0], vectors[leg, 1], vectors[leg, 2]
        c = 3 * leg
        out[0, c + 1], out[0, c + 2] = -z, y
        out[1, c], out[1, c + 2] = z, -x
        out[2, c], out[2, c + 1] = -y, x
    return out


@njit(cache=True)
def discrete_model(a_constant, b_constant, inertia_inv, dt, r_yaw, foot_offsets):
    """Exact discrete (A, B) over one MPC step (cmpc.LumpedModel.discrete), r_yaw the yaw rotation."""
    r_t = r_yaw.T
    inertia_world_inv = np.dot(np.dot(r_yaw, inertia_inv), r_t)
    a = a_constant.copy()
    for i in range(3):
        for j in range(3):
            a[RPY0 + i, OMEGA0 + j] = dt * r_t[i, j]
    b = b_constant.copy()
    angular = np.dot(inertia_world_inv, _skew_columns(foot_offsets))
    half_dt2 = 0.5 * dt * dt
    scaled_r = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            scaled_r[i, j] = half_dt2 * r_yaw[i, j]
    rpy_rows = np.dot(scaled_r.T, angular)  # numpy's (0.5 dt^2 R^T) @ angular, R^T a transposed view as there
    for i in range(3):
        for j in range(INPUT_DIM):
            b[OMEGA0 + i, j] = dt * angular[i, j]
            b[RPY0 + i, j] = rpy_rows[i, j]
    return a, b


@njit(cache=True)
def condensed_qp(a_constant, b_constant, inertia_inv, dt, r_yaw, foot_offsets, x0, reference, contacts, index,
                 weighted_rows, state_weights, steps, pairs, force_weight, blocks):
    """Hessian, gradient and stance columns of the condensed QP (CondensedConvexMpc.condensed_qp_reference).

    ``blocks`` (h + 1, 13, 12) is the caller's workspace; its last block stays zero.
    """
    a, b = discrete_model(a_constant, b_constant, inertia_inv, dt, r_yaw, foot_offsets)
    horizon = reference.shape[0]
    # B, AB, ..., A^(h-1) B from A = I + N, N^3 = 0 (cmpc_condensed.powers_times)
    n_b = np.dot(a, b) - b
    n2_b = np.dot(a, n_b) - n_b
    for d in range(horizon):
        for i in range(STATE_DIM):
            for j in range(INPUT_DIM):
                blocks[d, i, j] = b[i, j] + steps[d] * n_b[i, j] + pairs[d] * n2_b[i, j]
    flat_contacts = contacts.reshape(-1)
    n_columns = 0
    for k in range(flat_contacts.size):
        n_columns += FORCE_DIM * flat_contacts[k]
    columns = np.empty(n_columns, dtype=np.int64)
    c = 0
    for k in range(flat_contacts.size):
        if flat_contacts[k]:
            for axis in range(FORCE_DIM):
                columns[c] = FORCE_DIM * k + axis
                c += 1
    flat_blocks = blocks.reshape(-1)
    n_rows = weighted_rows.size
    prediction = np.empty((n_rows, n_columns))
    for r in range(n_rows):
        for c in range(n_columns):
            prediction[r, c] = flat_blocks[index[r, columns[c]]]
    # A x0, ..., A^h x0 against the reference, on the weighted rows only
    n_x = np.dot(a, x0) - x0
    n2_x = np.dot(a, n_x) - n_x
    error = np.empty(n_rows)
    for r in range(n_rows):
        row = weighted_rows[r]
        d, i = row // STATE_DIM, row % STATE_DIM
        free = x0[i] + steps[d + 1] * n_x[i] + pairs[d + 1] * n2_x[i]
        target = reference[d, i] if i < STATE_DIM - 1 else 0.0
        error[r] = free - target
    weighted = np.empty((n_rows, n_columns))
    doubled = np.empty((n_rows, n_columns))
    for r in range(n_rows):
        for c in range(n_columns):
            weighted[r, c] = state_weights[r] * prediction[r, c]
            doubled[r, c] = 2.0 * weighted[r, c]
    hessian = 2.0 * np.dot(prediction.T, weighted)
    diagonal = 2.0 * force_weight
    for c in range(n_columns):
        hessian[c, c] += diagonal
    gradient = np.dot(doubled.T, error)
    return hessian, gradient, columns
