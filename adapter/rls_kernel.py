"""Compiled twin of one recursive least-squares update (adapter.rls, eqs. 3-5): one call instead of some fifteen numpy calls.

The same operations in the same order as `RecursiveLeastSquares.update`'s numpy path, in place on
the filter's own arrays, so either path can take over at any update. The products P psi, psi^T P psi
and psi^T W go to BLAS (numba's ``np.dot``) as numpy's ``@`` does; the rank-one updates are loops that
form each term as numpy's ``np.outer(...) * s`` does, so P stays exactly symmetric
(`tests/test_adapter_compiled.py` holds the two paths together).
"""

from __future__ import annotations

import numpy as np
from numba import njit

APPLIED, SKIPPED = 0, 1  # outcome codes of `rls_update`


@njit(cache=True)
def rls_update(weights, covariance, features, target, measurement_noise, process_noise, max_trace, figures):
    """One update in place; returns APPLIED or SKIPPED (nothing changed) and writes into ``figures`` (6,):
    ||K||, psi^T K, |psi|^2, 1.0 if the trace was capped, trace(P) after the update, ||W||_F after it."""
    covariance_features = np.dot(covariance, features)  # P psi
    innovation_variance = measurement_noise + np.dot(features, covariance_features)
    residual = target - np.dot(features, weights)
    if not (innovation_variance > 0.0 and np.isfinite(innovation_variance) and np.all(np.isfinite(residual))):
        return SKIPPED
    inverse_variance = 1.0 / innovation_variance
    gain = covariance_features * inverse_variance  # eq. 3
    rows, outputs = weights.shape
    for i in range(rows):  # eq. 4
        for j in range(outputs):
            weights[i, j] += gain[i] * residual[j]
    for i in range(rows):  # eq. 5 as P - (P psi)(P psi)^T / s
        for j in range(rows):
            covariance[i, j] -= covariance_features[i] * covariance_features[j] * inverse_variance
    for i in range(rows):
        covariance[i, i] += process_noise
    trace = np.trace(covariance)
    figures[3] = 0.0
    if trace > max_trace:
        scale = max_trace / trace
        for i in range(rows):
            for j in range(rows):
                covariance[i, j] *= scale
        figures[3] = 1.0
        trace = np.trace(covariance)
    squares = 0.0
    for i in range(rows):
        for j in range(outputs):
            squares += weights[i, j] * weights[i, j]
    figures[4], figures[5] = trace, np.sqrt(squares)
    figures[0] = np.sqrt(np.dot(gain, gain))
    figures[1] = np.dot(features, gain)
    figures[2] = np.dot(features, features)
    return APPLIED
