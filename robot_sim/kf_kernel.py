"""Compiled twin of the linear KF step (`linear_kf.LinearKFEstimator.step_checked`): trust, slip gates, prior, correction.

The same arithmetic as the reference filter, written as loops that numba compiles, on the reference
filter's own arrays (state X and the prior input holding P), so either implementation can take over
from the other at any tick. `robot_sim/estimator_kernel.py` calls `kf_update` once per estimator tick;
`tests/test_compiled_tick.py` compares the two on the same inputs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robot_sim.constants import NUM_LEGS
from robot_sim.linear_kf import (BLOCK_ROWS, BLOCK_STATES, COVARIANCE_SIZE, HORIZONTAL_DET_LIMIT_M4,
                                 HORIZONTAL_SHRINK_FACTOR)


@njit(cache=True)
def _trust(phase, window):
    """Contact trust of one foot (linear_kf._trust)."""
    ramp = (phase if phase < 0.5 else 1.0 - phase) / window
    return 0.0 if ramp < 0.0 else ramp if ramp < 1.0 else 1.0


@njit(cache=True)
def _cholesky_solve(S, B, out):
    """out = S^-1 B for a symmetric positive definite S (n, n) and B (n, m), by Cholesky."""
    n, m = B.shape
    L = np.zeros((n, n))
    for j in range(n):
        total = S[j, j]
        for k in range(j):
            total -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(total)
        for i in range(j + 1, n):
            total = S[i, j]
            for k in range(j):
                total -= L[i, k] * L[j, k]
            L[i, j] = total / L[j, j]
    for col in range(m):
        for i in range(n):
            total = B[i, col]
            for k in range(i):
                total -= L[i, k] * out[k, col]
            out[i, col] = total / L[i, i]
        for i in range(n - 1, -1, -1):
            total = out[i, col]
            for k in range(i + 1, n):
                total -= L[k, i] * out[k, col]
            out[i, col] = total / L[i, i]


@njit(cache=True)
def _prior(P_flat, suspicion, fused_variance, vertical, params, P_prior, CP, S):
    """P^- = A sym(P) A^T + Q, C P^- and S = C P^- C^T + R of one axis block (the reference tabulates these).

    params[7:] = [body position noise, body velocity noise, foot process noise per step,
    offset sensor noise, foot height sensor noise, padding variance].
    """
    dt = params[0]
    q_position, q_velocity, q_foot = params[7], params[8], params[9]
    r_offset, r_height, padding = params[10], params[11], params[12]
    n = BLOCK_STATES
    for i in range(n):
        for j in range(n):
            P_prior[i, j] = 0.5 * (P_flat[i * n + j] + P_flat[j * n + i])
    for j in range(n):  # A P: row 0 += dt row 1
        P_prior[0, j] += dt * P_prior[1, j]
    for i in range(n):  # (A P) A^T: column 0 += dt column 1
        P_prior[i, 0] += dt * P_prior[i, 1]
    P_prior[0, 0] += q_position
    P_prior[1, 1] += q_velocity
    for leg in range(NUM_LEGS):
        P_prior[2 + leg, 2 + leg] += q_foot * suspicion[leg]
    for j in range(n):  # rows of C: offsets p - p_foot, fused velocity, foot heights (vertical block only)
        for leg in range(NUM_LEGS):
            CP[leg, j] = P_prior[0, j] - P_prior[2 + leg, j]
            CP[NUM_LEGS + 1 + leg, j] = P_prior[2 + leg, j] if vertical else 0.0
        CP[NUM_LEGS, j] = P_prior[1, j]
    for a in range(BLOCK_ROWS):
        for leg in range(NUM_LEGS):
            S[a, leg] = CP[a, 0] - CP[a, 2 + leg]
            S[a, NUM_LEGS + 1 + leg] = CP[a, 2 + leg] if vertical else 0.0
        S[a, NUM_LEGS] = CP[a, 1]
    for leg in range(NUM_LEGS):
        S[leg, leg] += r_offset
        S[NUM_LEGS + 1 + leg, NUM_LEGS + 1 + leg] += r_height * suspicion[leg] if vertical else padding
    S[NUM_LEGS, NUM_LEGS] += fused_variance


@njit(cache=True)
def _slip_gates(X, R, omega_body, accel_world, contact, phase, window, dt, start, full, gates):
    """Per-foot trust factor from the foot's horizontal world speed above the stillest stance foot's
    (LinearKFEstimator._slip_gates)."""
    vx, vy = X[0, 1] + dt * accel_world[0], X[1, 1] + dt * accel_world[1]
    wx, wy, wz = omega_body[0], omega_body[1], omega_body[2]
    speeds = np.empty(NUM_LEGS)
    stillest = np.inf
    for leg in range(NUM_LEGS):
        px, py, pz = contact[leg, 0], contact[leg, 1], contact[leg, 2]
        fx = wy * pz - wz * py + contact[leg, 3]
        fy = wz * px - wx * pz + contact[leg, 4]
        fz = wx * py - wy * px + contact[leg, 5]
        ux = vx + R[0, 0] * fx + R[0, 1] * fy + R[0, 2] * fz
        uy = vy + R[1, 0] * fx + R[1, 1] * fy + R[1, 2] * fz
        speeds[leg] = math.sqrt(ux * ux + uy * uy)
        if _trust(phase[leg], window) > 0.0 and speeds[leg] < stillest:
            stillest = speeds[leg]
    if stillest == np.inf:
        stillest = 0.0
    for leg in range(NUM_LEGS):
        excess = speeds[leg] - stillest
        if full > start:
            gates[leg] = min(1.0, max(0.0, (full - excess) / (full - start)))
        else:
            gates[leg] = 1.0 if excess < start else 0.0


@njit(cache=True)
def kf_update(X, prior_input, R, omega_body, accel_world, contact, phase, params):
    """One predict/correct step of the linear KF on the reference filter's arrays (LinearKFEstimator.step_checked).

    X (4, 6) rows x, y, z, 0; prior_input (2, 42) = [vec P, noise scales, 1] per block; contact (4, 6)
    foot positions and velocities relative to the trunk; params = [dt, trust window, high suspect
    number, foot velocity sensor noise, slip gate start and full speeds (m/s, inf: off), unused, then the
    noise values `_prior` reads].
    """
    dt, window, suspect, velocity_noise = params[0], params[1], params[2], params[3]
    trust, suspicion = np.empty(NUM_LEGS), np.empty(NUM_LEGS)
    gates = np.ones(NUM_LEGS)
    if params[4] != np.inf:
        _slip_gates(X, R, omega_body, accel_world, contact, phase, window, dt, params[4], params[5], gates)
    information = 0.0
    for leg in range(NUM_LEGS):
        trust[leg] = _trust(phase[leg], window) * gates[leg]
        suspicion[leg] = 1.0 + suspect * (1.0 - trust[leg])
        information += 1.0 / suspicion[leg]
    fused_variance = velocity_noise / information
    for block in range(2):
        for leg in range(NUM_LEGS):
            prior_input[block, COVARIANCE_SIZE + leg] = suspicion[leg]
        prior_input[block, COVARIANCE_SIZE + NUM_LEGS] = fused_variance
    P_priors = np.empty((2, BLOCK_STATES, BLOCK_STATES))
    CPs = np.empty((2, BLOCK_ROWS, BLOCK_STATES))
    Ss = np.empty((2, BLOCK_ROWS, BLOCK_ROWS))
    for block in range(2):
        _prior(prior_input[block, :COVARIANCE_SIZE], suspicion, fused_variance, block == 1, params,
               P_priors[block], CPs[block], Ss[block])
    for axis in range(3):  # predict: p += dt v, v += dt a
        X[axis, 0] += dt * X[axis, 1]
        X[axis, 1] += dt * accel_world[axis]
    innovation = np.zeros((4, BLOCK_ROWS))
    weights = np.empty(NUM_LEGS)
    weight_sum = 0.0
    for leg in range(NUM_LEGS):
        weights[leg] = trust[leg] / (suspicion[leg] * information)
        weight_sum += weights[leg]
    offsets = np.empty((3, NUM_LEGS))
    for axis in range(3):
        for leg in range(NUM_LEGS):
            offsets[axis, leg] = R[axis, 0] * contact[leg, 0] + R[axis, 1] * contact[leg, 1] + R[axis, 2] * contact[leg, 2]
            innovation[axis, leg] = (X[axis, 2 + leg] - X[axis, 0]) - offsets[axis, leg]
    qv, uv = np.zeros(3), np.zeros(3)
    for leg in range(NUM_LEGS):
        for axis in range(3):
            qv[axis] += weights[leg] * contact[leg, axis]
            uv[axis] += weights[leg] * contact[leg, 3 + axis]
    wx, wy, wz = omega_body[0], omega_body[1], omega_body[2]
    lx = wy * qv[2] - wz * qv[1] + uv[0]
    ly = wz * qv[0] - wx * qv[2] + uv[1]
    lz = wx * qv[1] - wy * qv[0] + uv[2]
    for axis in range(3):
        innovation[axis, NUM_LEGS] = -(R[axis, 0] * lx + R[axis, 1] * ly + R[axis, 2] * lz) - weight_sum * X[axis, 1]
    for leg in range(NUM_LEGS):
        innovation[2, NUM_LEGS + 1 + leg] = (1.0 - trust[leg]) * (X[2, 0] + offsets[2, leg]) - X[2, 2 + leg]
    gain_T = np.empty((BLOCK_ROWS, BLOCK_STATES))
    for block in range(2):
        P_prior, CP = P_priors[block], CPs[block]
        _cholesky_solve(Ss[block], CP, gain_T)
        for row in (2 * block, 2 * block + 1):
            for state in range(BLOCK_STATES):
                correction = 0.0
                for k in range(BLOCK_ROWS):
                    correction += innovation[row, k] * gain_T[k, state]
                X[row, state] += correction
        for i in range(BLOCK_STATES):
            for j in range(BLOCK_STATES):
                reduction = 0.0
                for k in range(BLOCK_ROWS):
                    reduction += gain_T[k, i] * CP[k, j]
                prior_input[block, i * BLOCK_STATES + j] = P_prior[i, j] - reduction
    if prior_input[0, 0] ** 2 > HORIZONTAL_DET_LIMIT_M4:  # horizontal block: shrink the position variance
        for k in range(1, BLOCK_STATES):
            prior_input[0, k] = 0.0
            prior_input[0, k * BLOCK_STATES] = 0.0
        prior_input[0, 0] /= HORIZONTAL_SHRINK_FACTOR
