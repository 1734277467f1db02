"""Recursive least squares with a random-walk parameter model (paper 3.4, eqs. 3-6).

One filter serves both uses of the paper. Weights ``W`` have shape (p, q) and predict ``y = W^T psi``:

- recursive DMDc: ``psi = [z_{t-1}; du_{t-1}]`` (p = n + m), ``y = z_t`` (q = n), ``W = [A B]^T``;
- MLP last layer: ``psi`` = the MLP embedding (p = 16, or 17 with a bias feature), ``y = v_t`` (q = 3).

Per update (paper eqs. 3-5, with R1 = k I):
``K = P psi / (R2 + psi^T P psi)``, ``W += K (y - W^T psi)^T``, ``P = P + R1 - K psi^T P``.

Safety: P is symmetrised when set and then kept exactly (bitwise) symmetric, because eq. 5 is applied
as ``P - (P psi)(P psi)^T / s`` whose floating-point product is symmetric; its trace is capped (a
uniform rescale that keeps its shape, see ``RlsConfig.max_covariance_trace``), which bounds every
eigenvalue. Updates with non-finite inputs, a non-finite residual or a non-positive innovation
variance are skipped and counted, never applied.

Gain magnitude: ``last_gain_norm`` is the Euclidean norm ``||K||_2`` of the gain vector K of eq. 3,
the figure the paper quotes (about 0.025 for the MLP filter and 0.0015 for DMDc). Its units are
those of 1/psi; ``last_correction_fraction = psi^T K`` in [0, 1) is the dimensionless share of the
residual removed at the sample.

Steady state of the random-walk filter (what sets how fast it follows a changing target). Along a
direction excited every update by features of energy ``|psi|^2``, write ``x = |psi|^2 P / R2`` for
the covariance P before an update. Eq. 5 then adds R1 and removes ``P^2 |psi|^2 / (R2 + |psi|^2 P)``,
and these balance when ``x^2 = q (1 + x)`` with the noise ratio on the feature scale
``q = |psi|^2 R1 / R2``. The per-update correction is ``k = psi^T K = x / (1 + x)``, so
``q = k^2 / (1 - k)``: k depends on R1, R2 and the feature scale only through q. Each update moves
the estimate by k of the residual, a first-order low-pass ``H(w) = k / (1 - (1 - k) e^{-i w dt})``
for updates every dt. To follow a fraction a of a sinusoid's amplitude at w, solve ``|H(w)| = a``
for k (a quadratic in 1 - k) and set ``R2 = |psi|^2 R1 (1 - k) / k^2`` (``tracking_measurement_noise``).
With the paper's R1 = 1e-3, R2 = 1e3 and features of energy 17 (the MLP's 16 LayerNorm outputs
and the bias), q = 1.7e-5 and k = 0.004: a low-pass at 0.03 Hz, which keeps 10 % of a 0.33 Hz sway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SKIP_NON_FINITE_INPUT = "non-finite features or target"
SKIP_BAD_INNOVATION = "non-positive or non-finite innovation variance"
SKIP_NON_FINITE_RESIDUAL = "non-finite residual"
DEFAULT_TRACE_RATIO = 10.0  # max trace(P) as a multiple of trace(P0) when no absolute cap is given


@dataclass(frozen=True)
class RlsConfig:
    """Noise levels and covariance cap of one recursive least-squares filter."""

    process_noise: float = 1e-3  # k of R1 = k I, added to P per update (units of W^2)
    measurement_noise: float = 1e5  # R2, scalar (units of y^2); the paper uses 1e5 (DMDc), 1e3 (MLP)
    max_covariance_trace: float | None = None  # absolute cap on trace(P); None: DEFAULT_TRACE_RATIO * trace(P0)
    frozen: bool = False  # start with updates off

    def __post_init__(self) -> None:
        if self.process_noise < 0.0 or self.measurement_noise <= 0.0:
            raise ValueError(
                f"need process_noise >= 0 and measurement_noise > 0, got {self.process_noise}, "
                f"{self.measurement_noise}"
            )


class RecursiveLeastSquares:
    """Multi-output RLS filter for weights W (p, q) with ``y = W^T psi``.

    ``compiled``: updates run as one numba kernel (``adapter.rls_kernel``); False keeps the numpy path, its oracle.
    """

    def __init__(self, initial_weights: np.ndarray, initial_covariance: np.ndarray, config: RlsConfig,
                 compiled: bool = False) -> None:
        self.config = config
        self._kernel = None
        if compiled:
            from adapter.rls_kernel import rls_update  # noqa: PLC0415 - numba only for the compiled path

            self.use_kernel(rls_update)
        self.frozen = config.frozen
        self._initial_weights = np.array(initial_weights, dtype=np.float64, ndmin=2)
        self._initial_covariance = np.array(initial_covariance, dtype=np.float64)
        num_features = self._initial_weights.shape[0]
        if self._initial_covariance.shape != (num_features, num_features):
            raise ValueError(
                f"covariance shape {self._initial_covariance.shape} does not match {num_features} features"
            )
        initial_trace = float(np.trace(self._initial_covariance))
        self.max_covariance_trace = (
            config.max_covariance_trace
            if config.max_covariance_trace is not None
            else DEFAULT_TRACE_RATIO * max(initial_trace, num_features * config.process_noise)
        )
        self.reset()

    def use_kernel(self, rls_update) -> None:
        """Update by the compiled kernel (``adapter.rls_kernel.rls_update``) from now on."""
        self._kernel, self._figures, self._arguments = rls_update, np.zeros(6), None

    def reset(self) -> None:
        """Return to the initial weights and covariance; clear the counters."""
        self._weights = self._initial_weights.copy()
        self._covariance = 0.5 * (self._initial_covariance + self._initial_covariance.T)
        self.num_updates = 0
        self.num_skipped = 0
        self.num_trace_clips = 0
        self.last_gain_norm = 0.0
        self.last_correction_fraction = 0.0
        self.last_feature_energy = 0.0
        self.last_skip_reason = ""
        self._sizes: tuple[float, float] | None = None  # (trace P, ||W||) from the last compiled update
        self._arguments: tuple | None = None  # compiled_arguments of this run's arrays

    @property
    def weights(self) -> np.ndarray:
        """Current W (p, q) as a live read-only view (copy it to keep a snapshot)."""
        view = self._weights.view()
        view.flags.writeable = False
        return view

    @property
    def covariance(self) -> np.ndarray:
        """Current P (p, p) as a live read-only view."""
        view = self._covariance.view()
        view.flags.writeable = False
        return view

    @property
    def covariance_trace(self) -> float:
        """trace(P), bounded by ``max_covariance_trace``."""
        return float(self._covariance.trace()) if self._sizes is None else self._sizes[0]

    @property
    def weight_norm(self) -> float:
        """Frobenius norm of W."""
        if self._sizes is not None:
            return self._sizes[1]
        return float(np.sqrt(np.einsum("ij,ij->", self._weights, self._weights)))

    @property
    def num_features(self) -> int:
        """p, the length of psi."""
        return self._weights.shape[0]

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Return ``W^T psi``, shape (q,)."""
        return features @ self._weights

    def update(self, features: np.ndarray, target: np.ndarray) -> bool:
        """Apply one rank-one update with ``(psi, y)``; return False if frozen or skipped."""
        if self.frozen:
            return False
        if self._kernel is not None:
            return self._update_compiled(features, target)
        covariance_features = self._covariance @ features  # P psi
        innovation_variance = self.config.measurement_noise + features @ covariance_features
        residual = target - features @ self._weights
        # A non-finite psi or y makes these non-finite too, so one check covers inputs and results.
        if not (innovation_variance > 0.0 and np.isfinite(innovation_variance) and np.isfinite(residual).all()):
            return self._skip(self._skip_reason(features, target, innovation_variance))
        inverse_variance = 1.0 / innovation_variance
        gain = covariance_features * inverse_variance  # eq. 3
        self._weights += np.outer(gain, residual)  # eq. 4
        # eq. 5 as P - (P psi)(P psi)^T / s: the product is exactly symmetric, so P stays symmetric
        self._covariance -= np.outer(covariance_features, covariance_features) * inverse_variance
        self._covariance.flat[:: self.num_features + 1] += self.config.process_noise
        self._bound_trace()
        self.num_updates += 1
        self.last_gain_norm = float(np.sqrt(gain @ gain))
        self.last_correction_fraction = float(features @ gain)
        self.last_feature_energy = float(features @ features)
        return True

    def _update_compiled(self, features: np.ndarray, target: np.ndarray) -> bool:
        """``update`` by the kernel, in place on W and P."""
        features = np.ascontiguousarray(features, dtype=np.float64)
        target = np.ascontiguousarray(target, dtype=np.float64)
        outcome = self._kernel(self._weights, self._covariance, features, target, self.config.measurement_noise,
                               self.config.process_noise, self.max_covariance_trace, self._figures)
        return self.count_compiled_update(outcome, features, target)

    def count_compiled_update(self, outcome: int, features: np.ndarray, target: np.ndarray) -> bool:
        """Count an update the kernel (``adapter.rls_kernel.rls_update``) made in place with ``figures``; its result."""
        if outcome:  # SKIPPED: nothing changed
            return self._skip(self._skip_reason(features, target, self.config.measurement_noise
                                                + features @ self._covariance @ features))
        gain_norm, fraction, energy, clipped, trace, norm = self._figures.tolist()  # Python floats, each one numpy call
        self.num_updates += 1
        self.num_trace_clips += int(clipped)
        self.last_gain_norm, self.last_correction_fraction, self.last_feature_energy = gain_norm, fraction, energy
        self._sizes = (trace, norm)
        return True

    def compiled_arguments(self) -> tuple:
        """What the kernel updates in place and its settings: (W, P, R2, R1, trace cap, figures), built once a run."""
        if self._arguments is None or self._arguments[0] is not self._weights:
            self._arguments = (self._weights, self._covariance, float(self.config.measurement_noise),
                               float(self.config.process_noise), float(self.max_covariance_trace), self._figures)
        return self._arguments

    def _bound_trace(self) -> None:
        """Rescale P if its trace exceeds the cap (a uniform scale keeps P symmetric and its shape)."""
        trace = self._covariance.trace()
        if trace > self.max_covariance_trace:
            self._covariance *= self.max_covariance_trace / trace
            self.num_trace_clips += 1

    @staticmethod
    def _skip_reason(features: np.ndarray, target: np.ndarray, innovation_variance: float) -> str:
        """Name the first failed check of a skipped update (slow path only)."""
        if not (np.isfinite(features).all() and np.isfinite(target).all()):
            return SKIP_NON_FINITE_INPUT
        if not (innovation_variance > 0.0 and np.isfinite(innovation_variance)):
            return SKIP_BAD_INNOVATION
        return SKIP_NON_FINITE_RESIDUAL

    def _skip(self, reason: str) -> bool:
        """Count a skipped update and remember why."""
        self.num_skipped += 1
        self.last_skip_reason = reason
        return False


def steady_state_correction(feature_energy: float, process_noise: float, measurement_noise: float) -> float:
    """Per-update correction ``k = psi^T K`` of the filter in steady state (module docstring)."""
    ratio = feature_energy * process_noise / measurement_noise  # q
    x = 0.5 * (ratio + np.sqrt(ratio * ratio + 4.0 * ratio))  # root of x^2 = q (1 + x)
    return float(x / (1.0 + x))


def tracked_fraction(correction: float, frequency_hz: float, period_s: float) -> float:
    """Amplitude share |H| of a sinusoid that an estimate corrected by ``correction`` per update follows."""
    pole = 1.0 - correction
    return float(correction / abs(1.0 - pole * np.exp(-2j * np.pi * frequency_hz * period_s)))


def tracking_measurement_noise(feature_energy: float, process_noise: float, frequency_hz: float,
                               period_s: float, fraction: float) -> float:
    """R2 at which the steady-state filter follows ``fraction`` of a sinusoid at ``frequency_hz``."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"tracked fraction must be in (0, 1), got {fraction}")
    a2, cosine = fraction * fraction, np.cos(2.0 * np.pi * frequency_hz * period_s)
    # |H| = a  <=>  (1 - a^2) m^2 - 2 (1 - a^2 cos) m + (1 - a^2) = 0 for the pole m = 1 - k; the root below 1
    b = 1.0 - a2 * cosine
    pole = (b - np.sqrt(b * b - (1.0 - a2) ** 2)) / (1.0 - a2)
    correction = 1.0 - pole
    return float(feature_energy * process_noise * pole / correction**2)
