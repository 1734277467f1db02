"""DMDc fit of the error-system model ``z_{t+1} = A z_t + B du_t`` (paper 3.2, eq. 2), files and errors.

The paper prints ``W = Z'(Z^T Z)^{-1} Z^T``; the least-squares solution of ``Z' ~ W Z`` is
``W = Z' Z^T (Z Z^T)^{-1} = Z' Z^+``, which is what is computed here, by ``numpy.linalg.lstsq`` on
``Z^T W^T = Z'^T`` (an SVD: no normal equations, so the condition number is not squared).

P0 for the recursive updates (3.4.1): the paper sets ``P0 = Z Z^T``, the information matrix of the
fit data, where Bayesian RLS would use its inverse ``sigma^2 (Z Z^T)^-1``. The gain depends only on
P/R2 and R1/R2. For 4 min of 50 Hz data with errors of about 0.1 (a simulated check), ``Z Z^T`` with
R2 = 1e5 gives gains ||K|| of order 1e-3, as the paper reports (0.0015); the inverse gives ~1e-7.
``rls_initial_covariance`` offers both; the default is the paper's.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from adapter.artifact_io import ArtifactFileError, read_artifact, require_array, write_artifact
from adapter.delay_embedding import Snapshots

DMDC_FILE_KIND = "cheetah_adapt.dmdc_model"
DMDC_FORMAT_VERSION = 1
DMDC_REMEDY = "refit the model with adapter.dmdc.fit_dmdc and save it with adapter.dmdc.save_dmdc"

CovarianceForm = Literal["gram", "inverse_gram"]


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class DmdcModel:
    """Error-system model: A (n, n), B (n, m), the fit data's Gram matrix Z Z^T (n+m, n+m), metadata."""

    A: np.ndarray
    B: np.ndarray
    gram: np.ndarray  # Z Z^T of the fit data: the paper's P0 (section 3.4.1)
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n, m = self.B.shape
        if self.A.shape != (n, n) or self.gram.shape != (n + m, n + m):
            raise ValueError(f"inconsistent shapes: A {self.A.shape}, B {self.B.shape}, gram {self.gram.shape}")

    @property
    def state_dim(self) -> int:
        """n, the size of z."""
        return self.A.shape[0]

    @property
    def input_dim(self) -> int:
        """m, the size of du."""
        return self.B.shape[1]

    def predict(self, states: np.ndarray, command_offsets: np.ndarray) -> np.ndarray:
        """One step ``A z + B du`` for (n,) vectors or (K, n) and (K, m) stacks."""
        return states @ self.A.T + command_offsets @ self.B.T

    def stacked_weights(self) -> np.ndarray:
        """Return ``W = [A B]^T`` of shape (n+m, n): the RLS weights with features ``[z; du]``."""
        return np.concatenate([self.A, self.B], axis=1).T.copy()

    def with_stacked_weights(self, weights: np.ndarray) -> DmdcModel:
        """New model with A, B taken from RLS weights ``W = [A B]^T``; gram and metadata are kept."""
        state_rows, input_rows = split_stacked_weights(weights, self.state_dim)
        return DmdcModel(A=state_rows.T.copy(), B=input_rows.T.copy(), gram=self.gram, metadata=self.metadata)


def split_stacked_weights(weights: np.ndarray, state_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Views ``(A^T, B^T)`` of RLS weights ``W = [A B]^T`` of shape (n+m, n)."""
    return weights[:state_dim], weights[state_dim:]


def fit_dmdc(snapshots: Snapshots, ridge: float = 0.0, metadata: Mapping[str, object] | None = None) -> DmdcModel:
    """Least-squares A, B from snapshots; ``ridge`` > 0 adds ``ridge * ||[A B]||_F^2`` to the loss."""
    if ridge < 0.0:
        raise ValueError(f"ridge must be >= 0, got {ridge}")
    design = snapshots.inputs.T
    targets = snapshots.next_states.T
    num_features = design.shape[1]
    state_dim = targets.shape[1]
    if ridge > 0.0:
        design = np.vstack([design, np.sqrt(ridge) * np.eye(num_features)])
        targets = np.vstack([targets, np.zeros((num_features, state_dim))])
    weights, _, rank, singular_values = np.linalg.lstsq(design, targets, rcond=None)
    state_rows, input_rows = split_stacked_weights(weights, state_dim)
    residual = snapshots.next_states.T - snapshots.inputs.T @ weights
    fit_info = {
        "num_transitions": snapshots.num_transitions,
        "ridge": float(ridge),
        "rank": int(rank),
        "condition_number": float(singular_values[0] / max(singular_values[-1], np.finfo(float).tiny)),
        "rms_one_step_residual": float(np.sqrt(np.mean(residual**2))),
    }
    return DmdcModel(
        A=np.ascontiguousarray(state_rows.T),
        B=np.ascontiguousarray(input_rows.T),
        gram=snapshots.inputs @ snapshots.inputs.T,
        metadata={**fit_info, **(metadata or {})},
    )


def rls_initial_covariance(model: DmdcModel, form: CovarianceForm = "gram", scale: float = 1.0) -> np.ndarray:
    """P0 for the recursive DMDc filter: ``scale * Z Z^T`` (paper) or ``scale * (Z Z^T)^-1`` (Bayesian)."""
    if form == "gram":
        return scale * model.gram.copy()
    if form == "inverse_gram":
        return scale * np.linalg.pinv(model.gram, hermitian=True)
    raise ValueError(f"unknown covariance form '{form}', use 'gram' or 'inverse_gram'")


def one_step_residuals(model: DmdcModel, snapshots: Snapshots) -> np.ndarray:
    """Residuals ``z_{t+1} - (A z_t + B du_t)``, shape (K, n)."""
    states = snapshots.inputs[: model.state_dim].T
    offsets = snapshots.inputs[model.state_dim :].T
    return snapshots.next_states.T - model.predict(states, offsets)


def multi_step_errors(
    model: DmdcModel, states: np.ndarray, command_offsets: np.ndarray, segment_id: np.ndarray, horizon: int
) -> np.ndarray:
    """Open-loop errors (predicted - recorded) k = 1..horizon steps ahead, shape (num_starts, horizon, n)."""
    segment_id = np.asarray(segment_id)
    breaks = np.concatenate([[0], np.cumsum(segment_id[1:] != segment_id[:-1])])
    starts = np.flatnonzero(breaks[horizon:] == breaks[: breaks.size - horizon])
    predicted = states[starts]
    errors = np.empty((starts.size, horizon, model.state_dim))
    for ahead in range(horizon):
        predicted = model.predict(predicted, command_offsets[starts + ahead])
        errors[:, ahead] = predicted - states[starts + ahead + 1]
    return errors


def save_dmdc(path: str | pathlib.Path, model: DmdcModel) -> pathlib.Path:
    """Write the model to a versioned ``.npz`` file."""
    arrays = {"A": model.A, "B": model.B, "gram": model.gram}
    return write_artifact(path, DMDC_FILE_KIND, DMDC_FORMAT_VERSION, arrays, model.metadata)


def load_dmdc(
    path: str | pathlib.Path, expected_state_dim: int | None = None, expected_input_dim: int | None = None
) -> DmdcModel:
    """Read a model saved by ``save_dmdc``; raise ArtifactFileError naming the file on any mismatch."""
    arrays, metadata = read_artifact(path, DMDC_FILE_KIND, DMDC_FORMAT_VERSION, DMDC_REMEDY)
    if "A" not in arrays or "B" not in arrays or arrays["B"].ndim != 2:
        raise ArtifactFileError(f"{path}: arrays 'A' and a 2-D 'B' are required; {DMDC_REMEDY}")
    state_dim, input_dim = arrays["B"].shape
    for name, expected, found in (("state", expected_state_dim, state_dim), ("input", expected_input_dim, input_dim)):
        if expected is not None and expected != found:
            raise ArtifactFileError(
                f"{path}: model {name} size is {found}, this adapter needs {expected} "
                f"(check N_e and the command layout in the config); {DMDC_REMEDY}"
            )
    state_matrix = require_array(path, arrays, "A", (state_dim, state_dim), DMDC_REMEDY)
    input_matrix = require_array(path, arrays, "B", (state_dim, input_dim), DMDC_REMEDY)
    gram = require_array(path, arrays, "gram", (state_dim + input_dim,) * 2, DMDC_REMEDY)
    return DmdcModel(A=state_matrix, B=input_matrix, gram=gram, metadata=metadata)
