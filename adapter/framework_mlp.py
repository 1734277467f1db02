"""The framework policy's MLP step of one tick: input checks, the estimate, du_ss, the reference and the error.

Two ways to the same numbers. `MlpStep.run` without a tick kernel is the step as it was first written
(the safety checker on each input, then `FinetunedSteadyStateEstimator`'s estimate, inversion and
estimate at u + du_ss, then the check of the error): the oracle, and the path of the numpy tick. With
the tick kernel (``use_kernel``, `adapter.tick_kernel`; the policy gives it once the compiled kernels
are loaded, unless ``fused: false``) all of it is one compiled call, the estimate for the executed
command included, and the safety checker runs only to name a fault the kernel found.
`tests/test_adapter_fused_tick.py` holds the two together to the bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from adapter.framework_config import FrameworkConfig
from adapter.mlp_finetune import INVERSION_DAMPING, JACOBIAN_STEP, FinetunedSteadyStateEstimator, SteadyStateEstimate
from adapter.mlp_windows import MLP_RATE_HZ, sample_rows
from adapter.policy import COMMAND_SIZE
from adapter.safety import AdapterSafety, SafetyFault
from common.timing import ROBOT_RATE_HZ


TIME_TOLERANCE_S = 1e-4  # robot time stamps closer than this are the same instant
# A lost robot state is stood in for by its neighbour, one robot period (2 ms) away: the MLP's window takes the
# state nearest each 100 Hz sample time within this, and a tick that comes one state early or late (its boundary
# state lost) still follows the last by one adapter period. Without loss every pick is the exact state, as with
# TIME_TOLERANCE_S; with any loss the adapter would otherwise hold its tape at zero (docs/link_faults.md).
STATE_GAP_TOLERANCE_S = 1.0 / ROBOT_RATE_HZ + TIME_TOLERANCE_S


class MlpStepResult(NamedTuple):
    """One tick's MLP step: a fault, or the estimate, the reference and the error; du_ss either way."""

    fault: SafetyFault | None  # the first failed check (the rest is then None)
    rows: np.ndarray  # the history rows at the MLP's sample times
    offset: np.ndarray  # du_ss of this tick (the last tick's when the inputs failed)
    estimate: SteadyStateEstimate | None = None  # for the operator's command (unfused step)
    reference: np.ndarray | None = None  # v_ss the MPC regulates to
    error: np.ndarray | None = None  # e = reference - v
    update: tuple[np.ndarray, np.ndarray] | None = None  # the fused step's phi and target for the MLP update


class MlpStep:
    """The MLP step of `FrameworkPolicy`'s tick, unfused (the oracle) or as one compiled call (module docstring)."""

    def __init__(self, mlp: FinetunedSteadyStateEstimator, safety: AdapterSafety, config: FrameworkConfig,
                 max_offset: np.ndarray):
        self.mlp, self.safety, self.config, self.max_offset = mlp, safety, config, max_offset
        self.history_steps = mlp.network.config.history_steps
        self.kernel = None  # adapter.tick_kernel, once given

    def use_kernel(self, tick_kernel) -> None:
        """Run the step as one compiled call (``adapter.tick_kernel``) from now on; the MLP must be on its kernels."""
        network, mlp, config = self.mlp._kernel, self.mlp, self.config
        self.kernel = tick_kernel
        self._network_arguments = (network.shift_map, *network.net, network.head_weight, network.head_bias)
        self._settings = (mlp.config.use_bias_feature, mlp.config.form == "replace", JACOBIAN_STEP, INVERSION_DAMPING,
                          config.reference_jacobian == "analytic")
        self._pairing = {"operator": tick_kernel.OPERATOR, "executed": tick_kernel.EXECUTED,
                         "compensated": tick_kernel.COMPENSATED}[mlp.config.regressor]
        self._correction_form = mlp.config.form == "correction"
        self._update = (np.empty(mlp.num_features), np.empty(COMMAND_SIZE))  # the update's phi and target, each tick

    def rows(self, times: np.ndarray, now_s: float) -> np.ndarray | None:
        """History rows nearest the MLP's 100 Hz sample times ending now, or None while any is missing."""
        if self.mlp.kernels is None:
            return sample_rows(times, now_s, self.history_steps, STATE_GAP_TOLERANCE_S)
        rows, found = self.mlp.kernels.sample_rows(np.ascontiguousarray(times), now_s, self.history_steps, MLP_RATE_HZ,
                                                   STATE_GAP_TOLERANCE_S)
        return rows if found else None

    def run(self, history, now_s: float, velocity: np.ndarray, offset: np.ndarray,
            mlp_on: bool) -> MlpStepResult | None:
        """The step at ``now_s`` for the measured ``velocity`` and the last tick's du_ss ``offset``; None while the
        history does not reach back over the MLP's window."""
        if self.kernel is not None and self.mlp.kernels is not None:
            fused = self._run_fused(history, now_s, velocity, offset, mlp_on)
            if fused is not None:
                return fused
        rows = self.rows(history.time_s, now_s)
        if rows is None:
            return None
        commands, contacts = history.command_operator[rows], history.contact_phase[rows]
        fault = self.safety.check({"operator command": commands, "contact phase": contacts, "velocity": velocity})
        if fault is not None:
            return MlpStepResult(fault, rows, offset)
        estimate = self.mlp.estimate(np.concatenate([commands.ravel(), contacts.ravel()]))
        offset, reference = self._reference(commands, contacts, estimate, offset)
        error = reference.velocity - velocity
        return MlpStepResult(self.safety.check({"error": error}), rows, offset, estimate, reference.velocity, error)

    def _inverts(self) -> bool:
        """Whether this tick inverts the learned map for du_ss (``reference: nominal`` once the MLP has learnt)."""
        return self.config.reference != "learned" and self.mlp.filter.num_updates > 0

    def _reference(self, commands: np.ndarray, contacts: np.ndarray, estimate, offset: np.ndarray):
        """(du_ss, the estimate the MPC regulates to) (``reference``, adapter.framework_policy's docstring)."""
        if not self._inverts():
            return np.zeros(COMMAND_SIZE), estimate
        offset = self.mlp.command_offset_for(commands, contacts, estimate.pretrained_velocity, offset,
                                             self.max_offset, self.config.reference_iterations,
                                             self.config.reference_jacobian == "analytic")
        return offset, self.mlp.estimate_for(commands + offset, contacts)

    def _run_fused(self, history, now_s, velocity, offset, mlp_on) -> MlpStepResult | None:
        """The step as one kernel call; None where only the unfused step can say what happened (missing rows, or
        a failure the checker does not name: never expected)."""
        config, kernel, as_array = self.config, self.kernel, np.ascontiguousarray
        pairing = self._pairing if mlp_on else kernel.NO_UPDATE
        outcome, values = kernel.mlp_passes(
            as_array(history.time_s, dtype=np.float64), float(now_s), self.history_steps, MLP_RATE_HZ,
            STATE_GAP_TOLERANCE_S,
            as_array(history.command_operator, dtype=np.float64), as_array(history.contact_phase, dtype=np.float64),
            as_array(history.command_total, dtype=np.float64), as_array(velocity, dtype=np.float64),
            as_array(offset, dtype=np.float64), self.max_offset, config.reference_iterations, self._inverts(), pairing,
            self._correction_form, float(config.max_error), *self._network_arguments, self.mlp.filter.weights,
            *self._settings, *self._update)
        if outcome == kernel.ROWS_MISSING:
            return None
        if outcome == kernel.INPUT_NOT_FINITE:
            rows = self.rows(history.time_s, now_s)
            commands, contacts = history.command_operator[rows], history.contact_phase[rows]
            fault = self.safety.check({"operator command": commands, "contact phase": contacts, "velocity": velocity})
            return None if fault is None else MlpStepResult(fault, rows, offset)
        size = COMMAND_SIZE
        offset, reference, error = values[:size], values[size:2 * size], values[2 * size:]  # three views, apart
        if outcome == kernel.ERROR_OUT_OF_RANGE:
            fault = self.safety.check({"error": error})
            return None if fault is None else MlpStepResult(fault, None, offset, None, reference, error)
        return MlpStepResult(None, None, offset, None, reference, error,
                             None if pairing == kernel.NO_UPDATE else self._update)

    def regressor_estimate(self, history, rows: np.ndarray, step: MlpStepResult) -> SteadyStateEstimate:
        """The MLP pass the update pairs with v: on the executed command u + du (default) or the operator's u."""
        estimate, pairing = step.estimate, self.mlp.config.regressor
        if pairing == "operator":
            return estimate
        executed = self.mlp.estimate_for(history.command_total[rows], history.contact_phase[rows])
        if pairing == "compensated":  # operator's features, the tape's effect removed
            return SteadyStateEstimate(estimate.velocity, executed.pretrained_velocity, estimate.features)
        return executed
