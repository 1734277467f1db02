"""The DMDc-MPC's condensed form: the stacked Hessian G and linear map F of ``1/2 U^T G U + (F z_0)^T U``.

``Z = Phi z_0 + Gamma U`` over the horizon gives ``G = Gamma^T Qbar Gamma + Rbar`` and ``F = Gamma^T Qbar Phi``;
both depend only on (A, B, Q, R), so they are built once per model (adapter.dmdc_mpc).
"""

from __future__ import annotations

import functools

import numpy as np

WEIGHT_RANK_TOLERANCE = 1e-12  # eigenvalues of Q below this fraction of the largest are treated as zero


def state_weight_matrix(error_weight: np.ndarray, n_delays: int, weight_all_delays: bool) -> np.ndarray:
    """Q for a newest-first delay embedding: error weights on block 0 only, or on every block."""
    block_weights = np.ones(n_delays) if weight_all_delays else np.eye(1, n_delays).ravel()
    return np.diag(np.kron(block_weights, np.asarray(error_weight, dtype=np.float64)))


def weight_root(weight: np.ndarray) -> np.ndarray:
    """Return L (r, n) with ``L^T L = weight`` for a symmetric PSD weight, r its numerical rank."""
    eigenvalues, eigenvectors = np.linalg.eigh(0.5 * (weight + weight.T))
    if eigenvalues[0] < -WEIGHT_RANK_TOLERANCE * max(eigenvalues[-1], 1.0):
        raise ValueError(f"state weight Q must be positive semidefinite, smallest eigenvalue {eigenvalues[0]}")
    keep = eigenvalues > WEIGHT_RANK_TOLERANCE * max(eigenvalues[-1], 0.0)
    return (eigenvectors[:, keep] * np.sqrt(eigenvalues[keep])).T


def condensed_matrices(
    A: np.ndarray, B: np.ndarray, state_weight_root: np.ndarray, stacked_offset_weight: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Return (G, F): the condensed Hessian (Hm, Hm) and the map (Hm, n) from z_0 to the linear term.

    With ``Q = L^T L`` only ``L A^k`` is needed (r rows per step, r = 3 for the newest-block Q), so
    ``L Gamma`` is (H r, H m) and ``L Phi`` is (H r, n) instead of (H n, .).
    """
    state_dim, input_dim = B.shape
    rank = state_weight_root.shape[0]
    weighted_powers = np.empty((horizon + 1, rank, state_dim))  # L A^k, k = 0..H
    weighted_powers[0] = state_weight_root
    for step in range(horizon):
        weighted_powers[step + 1] = weighted_powers[step] @ A
    weighted_impulse = np.zeros((horizon + 1, rank, input_dim))  # L A^k B, k = 0..H-1, then a zero block
    weighted_impulse[:horizon] = (weighted_powers[:horizon].reshape(-1, state_dim) @ B).reshape(horizon, rank, -1)
    blocks = weighted_impulse[_impulse_lag(horizon)]  # (H, H, r, m): block (i, j) = L A^(i-j) B
    weighted_gamma = blocks.transpose(0, 2, 1, 3).reshape(horizon * rank, horizon * input_dim)
    weighted_phi = weighted_powers[1:].reshape(horizon * rank, state_dim)
    hessian = weighted_gamma.T @ weighted_gamma + stacked_offset_weight
    return hessian, weighted_gamma.T @ weighted_phi


@functools.lru_cache(maxsize=8)
def _impulse_lag(horizon: int) -> np.ndarray:
    """Block (i, j) of Gamma is A^lag B with lag = i - j (z_{i+1} sees du_j); lag = horizon marks a zero block."""
    state_step, input_step = np.meshgrid(np.arange(horizon), np.arange(horizon), indexing="ij")
    lag = np.where(input_step <= state_step, state_step - input_step, horizon)
    lag.flags.writeable = False
    return lag

