"""Online finetuning of the steady-state MLP's last layer by recursive least squares (paper 3.4.2, eq. 6).

Two forms, both a linear model on the embedding features ``phi = [psi; 1]`` (or ``psi``):

- ``"correction"`` (default, recommended): ``v_ss_hat = head(psi) + C^T phi`` with ``C_0 = 0``; the filter
  learns C from the residual ``v - head(psi)``. At the start the estimate is exactly the pretrained one,
  so switching finetuning on changes nothing until data arrive. (Mathematically this equals RLS on the
  whole last layer started from the pretrained weights; keeping C separate makes "C = 0" bit-exact.)
- ``"replace"`` (the paper's literal "initialise W_0^MLP to zero"): ``v_ss_hat = W^T phi`` with ``W_0 = 0``.
  The estimate starts at zero and the pretrained last layer is thrown away, so ``e = v_ss_hat - v`` is
  ``-v`` at switch-on and the DMDc-MPC would brake the robot until the filter converges.

The bias feature (on by default) lets the filter learn a constant offset such as a payload's effect on
the steady-state speed; psi alone (16 LayerNorm outputs) cannot represent a constant exactly.
Pairing: ``phi`` from the observation ``o_{t-H:t}`` with ``v_t``, the estimate at the same tick (the
quantity the MLP was trained to predict).

Identification outside the adapter's own loop (``regressor``). The MLP estimates the base
controller's steady-state response to a command. Online, the robot executes ``u + du``, so ``v_t``
already contains the DMDc-MPC's response to its own offset. Pairing it with features of the
operator's ``u`` (``regressor: operator``, the first implementation) teaches the MLP that ``u`` gives
``v(u + du)``: the estimate moves towards whatever the MPC produced, the MPC regulates towards the
moved estimate, and only the MPC's du penalty slowly pulls the pair back. A transient learnt once
(the start-up acceleration) then stays: undisturbed, 0.92 m/s on average over 20 s against 1 m/s
commanded, du at -0.05, recovering over 30-40 s. With ``regressor: executed`` (the default before
``compensated``) the update's features come from the command the robot executed, ``u + du``, so the learnt map is the
base controller's own response whatever the MPC plays; the estimate fed to the MPC is still
computed from ``u``. With the tape moving with a disturbance (a sway the MPC answers), the
executed-command features carry the disturbance too, and the filter explains it through their
du-dependent directions: the estimate at ``u`` then hardly shows it (Figure 4: 0.05 of the base
controller's sway). ``regressor: compensated`` (default) takes the features of ``u``, which do not
move with the tape, and removes the tape's effect from the target with the pretrained map:
the update fits ``v_ss_hat(u)`` to ``v - (v_ss_pre(u + du) - v_ss_pre(u))``, so the learnt
correction is the disturbance's effect on the steady state at ``u`` (a disturbance observer on the
steady state). What the pretrained map mispredicts of the tape's effect (the robot's lag behind a
changing tape included) is learnt as disturbance. And updates wait until the operator's command
has been steady for ``settle_s`` (the offline data drop each episode's first seconds for the same reason: the MLP
models steady state, not transients). tools/paper/finetune_check.py measures each part alone.

Inverting the learned steady-state map (``command_offset_for``): the offset du for which the
finetuned estimate of the executed command u + du equals a target velocity (the pretrained estimate
for u, what the operator's command gives on the nominal robot). The framework policy uses it as the
steady-state offset its DMDc-MPC regulates about (adapter.framework_policy, ``reference: nominal``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from adapter.command_change import as_floats, moved
from adapter.mlp_numpy import OUTPUT_DIM, MlpNumpy
from adapter.rls import RecursiveLeastSquares, RlsConfig

FinetuneForm = Literal["correction", "replace"]
FinetuneRegressor = Literal["executed", "operator", "compensated"]
BIAS_FEATURE = 1.0  # constant appended to psi when use_bias_feature is on
PAPER_INITIAL_VARIANCE = 100.0  # P0_MLP = 100 I (paper 3.4.2)
PAPER_MLP_PROCESS_NOISE = 1e-3  # R1_MLP = 1e-3 I (paper 3.4.3)
PAPER_MLP_MEASUREMENT_NOISE = 1e3  # R2_MLP = 1e3 (m/s)^2 (paper 3.4.3)
DEFAULT_SETTLE_S = 1.0  # s after an operator command change before updates resume
COMMAND_CHANGE_TOLERANCE = 0.01  # rad/s, m/s: a command component moving more than this is a change
JACOBIAN_STEP = 0.01  # rad/s, m/s: finite-difference step of d v_ss_hat / d u (the MLP is piecewise linear)
INVERSION_DAMPING = 1e-3  # Tikhonov term of the Gauss-Newton step, so a flat direction does not blow du up


@dataclass(frozen=True)
class FinetuneConfig:
    """Form, features and filter settings of the MLP last-layer finetuning (flat, so YAML stays simple)."""

    form: FinetuneForm = "correction"
    use_bias_feature: bool = True
    initial_variance: float = PAPER_INITIAL_VARIANCE  # P0 = initial_variance * I, (m/s)^2 per unit feature^2
    process_noise: float = PAPER_MLP_PROCESS_NOISE  # k of R1 = k I
    measurement_noise: float = PAPER_MLP_MEASUREMENT_NOISE  # R2, (m/s)^2
    max_covariance_trace: float | None = None  # None: the RLS default cap (a multiple of trace(P0))
    frozen: bool = False  # start with updates off
    regressor: FinetuneRegressor = "compensated"  # command history of the update's features (module docstring)
    settle_s: float = DEFAULT_SETTLE_S  # s of a steady operator command before updates run (0: always)

    def __post_init__(self) -> None:
        if self.regressor not in ("executed", "operator", "compensated"):
            raise ValueError(f"unknown finetune regressor '{self.regressor}', use 'executed', 'operator' or "
                             "'compensated'")
        if self.settle_s < 0.0:
            raise ValueError(f"settle_s must not be negative, got {self.settle_s}")

    def rls_config(self) -> RlsConfig:
        """The recursive least-squares settings of this finetuner."""
        return RlsConfig(
            process_noise=self.process_noise,
            measurement_noise=self.measurement_noise,
            max_covariance_trace=self.max_covariance_trace,
            frozen=self.frozen,
        )


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class SteadyStateEstimate:
    """One tick's MLP output: the estimate used by the adapter, the pretrained one and the features."""

    velocity: np.ndarray  # v_ss_hat [omega_z, v_x, v_y], finetuned
    pretrained_velocity: np.ndarray  # the pretrained network's estimate, same layout
    features: np.ndarray  # phi = [psi; 1] (or psi), the RLS regressor


class FinetunedSteadyStateEstimator:
    """MLP numpy inference with an RLS-finetuned last layer in correction or replace form.

    ``compiled``: the estimate, the inversion and the filter run as numba kernels (``adapter.mlp_kernel``,
    ``adapter.rls_kernel``); False keeps the numpy path, their oracle.
    """

    def __init__(self, network: MlpNumpy, config: FinetuneConfig, compiled: bool = False) -> None:
        if config.form not in ("correction", "replace"):
            raise ValueError(f"unknown finetune form '{config.form}', use 'correction' or 'replace'")
        self.network = network
        self.config = config
        num_features = network.config.embedding_dim + int(config.use_bias_feature)
        self.filter = RecursiveLeastSquares(
            initial_weights=np.zeros((num_features, OUTPUT_DIM)),
            initial_covariance=config.initial_variance * np.eye(num_features),
            config=config.rls_config(),
        )
        self._kernel = self.kernels = None
        if compiled:
            from adapter import mlp_kernel, rls_kernel  # noqa: PLC0415 - numba only for the compiled path

            self.use_kernels(mlp_kernel, rls_kernel)

    def use_kernels(self, mlp_kernel, rls_kernel) -> None:
        """Run on the compiled kernels from now on (the modules ``adapter.mlp_kernel`` and ``adapter.rls_kernel``)."""
        self._kernel, self.kernels = mlp_kernel.CompiledMlp(self.network), mlp_kernel
        self.filter.use_kernel(rls_kernel.rls_update)

    @property
    def num_features(self) -> int:
        """Length of phi (embedding size, plus one with the bias feature)."""
        return self.filter.num_features

    def features(self, embedding: np.ndarray) -> np.ndarray:
        """phi from psi: psi with the bias feature appended when configured."""
        if self.config.use_bias_feature:
            return np.append(embedding, BIAS_FEATURE)
        return embedding

    def estimate(self, observation: np.ndarray) -> SteadyStateEstimate:
        """Run the MLP once and return the finetuned and pretrained estimates with the features."""
        if self._kernel is not None:
            return self._estimate_compiled(np.ascontiguousarray(observation, dtype=np.float64))
        embedding = self.network.embedding(observation)
        pretrained = self.network.head(embedding)
        features = self.features(embedding)
        learned = self.filter.predict(features)
        velocity = pretrained + learned if self.config.form == "correction" else learned
        return SteadyStateEstimate(velocity=velocity, pretrained_velocity=pretrained, features=features)

    def _estimate_compiled(self, observation: np.ndarray) -> SteadyStateEstimate:
        """``estimate`` by the kernel."""
        kernel = self._kernel
        velocity, pretrained, features = self.kernels.estimate(
            observation, *kernel.net, kernel.head_weight, kernel.head_bias, self.filter.weights,
            self.config.use_bias_feature, self.config.form == "replace")
        return SteadyStateEstimate(velocity=velocity, pretrained_velocity=pretrained, features=features)

    def estimate_for(self, commands: np.ndarray, contacts: np.ndarray) -> SteadyStateEstimate:
        """``estimate`` on a command history (H+1, 3) and contact-phase history (H+1, 4)."""
        return self.estimate(np.concatenate([commands.ravel(), contacts.ravel()]))

    def command_offset_for(self, commands: np.ndarray, contacts: np.ndarray, target: np.ndarray,
                           start: np.ndarray, limit: np.ndarray, iterations: int, analytic: bool = False) -> np.ndarray:
        """du in [-limit, limit] with finetuned v_ss_hat(commands + du) = ``target``: damped Gauss-Newton from ``start``.

        The Jacobian is taken by finite differences of a constant shift of the whole command history,
        or (``analytic``, compiled path only) exactly, by forward-mode differentiation (adapter.mlp_kernel).
        """
        if self._kernel is not None:
            return self._offset_compiled(commands, contacts, target, start, limit, iterations, analytic)
        if analytic:
            raise ValueError("the analytic Jacobian needs the compiled path (FinetunedSteadyStateEstimator(compiled=True))")
        offset = np.clip(np.asarray(start, dtype=float), -limit, limit)
        for _ in range(iterations):
            current = self.estimate_for(commands + offset, contacts).velocity
            jacobian = np.column_stack([
                (self.estimate_for(commands + offset + step, contacts).velocity - current) / JACOBIAN_STEP
                for step in JACOBIAN_STEP * np.eye(len(offset))])
            normal = jacobian.T @ jacobian + INVERSION_DAMPING * np.eye(len(offset))
            offset = np.clip(offset + np.linalg.solve(normal, jacobian.T @ (target - current)), -limit, limit)
        return offset

    def _offset_compiled(self, commands: np.ndarray, contacts: np.ndarray, target: np.ndarray, start: np.ndarray,
                         limit: np.ndarray, iterations: int, analytic: bool) -> np.ndarray:
        """``command_offset_for`` by the kernel: every iteration and MLP evaluation in one call."""
        kernel, as_array = self._kernel, np.ascontiguousarray
        observation = np.concatenate([np.ravel(commands), np.ravel(contacts)]).astype(np.float64, copy=False)
        return self.kernels.command_offset(
            observation, kernel.shift_map, as_array(target, dtype=np.float64), as_array(start, dtype=np.float64),
            as_array(limit, dtype=np.float64), iterations, *kernel.net, kernel.head_weight, kernel.head_bias,
            self.filter.weights, self.config.use_bias_feature, self.config.form == "replace", JACOBIAN_STEP,
            INVERSION_DAMPING, analytic)

    def update(self, estimate: SteadyStateEstimate, velocity_measured: np.ndarray) -> bool:
        """One eq. 6 update pairing ``estimate``'s features with the measured ``v``; False if frozen/skipped."""
        return self.filter.update(estimate.features, self.update_target(estimate, velocity_measured))

    def update_target(self, estimate: SteadyStateEstimate, velocity_measured: np.ndarray) -> np.ndarray:
        """What the filter fits ``estimate``'s features to: v, less the pretrained estimate in correction form."""
        if self.config.form == "correction":
            return velocity_measured - estimate.pretrained_velocity
        return velocity_measured


class SteadyCommandGate:
    """Says whether the operator's command has been steady for ``settle_s`` (finetuning on steady state only)."""

    def __init__(self, settle_s: float, tolerance: float = COMMAND_CHANGE_TOLERANCE) -> None:
        self.settle_s = settle_s
        self.tolerance = tolerance
        self.reset()

    def reset(self) -> None:
        """Forget the command: the next one starts a new settling period."""
        self._command: tuple[float, ...] | None = None
        self._since_s = 0.0

    def steady(self, time_s: float, command: np.ndarray) -> bool:
        """Record the command at ``time_s``; True once it has stayed within tolerance for ``settle_s``."""
        command = as_floats(command)
        if self._command is None or moved(command, self._command, self.tolerance):
            self._command, self._since_s = command, time_s
        return time_s - self._since_s >= self.settle_s
