"""The learning half of the framework policy's tick (adapter.framework_policy): embedding, finetuning, new model.

`FrameworkLearning` is the part of `FrameworkPolicy` that pushes the error into the delay embedding and
runs the finetuning that is on: the MLP's last layer (eq. 6) and the DMDc model (eqs. 3-5), followed by
the MPC's G and F of an updated model. ``_learn_unfused`` does it step by step (the oracle, and the numpy
tick's path); ``_learn_fused`` in one compiled call (`adapter.tick_kernel.learn_step`, the same kernels
on the same numbers), once the policy has its kernels and ``fused`` is on.
"""

from __future__ import annotations

import numpy as np

from adapter.dmdc import split_stacked_weights
from adapter.framework_mlp import MlpStepResult
from adapter.policy import Observation, StatusFlag

NO_STATE = np.empty(0)  # z_{t-1} for the learning kernel when there is none
NO_FLAGS, FROZEN_FLAGS = int(StatusFlag.NONE), int(StatusFlag.LEARNING_FROZEN)  # as plain ints (enum ops are slow)
MLP_FINETUNE_BIT, DMDC_FINETUNE_BIT = int(StatusFlag.MLP_FINETUNE_ON), int(StatusFlag.DMDC_FINETUNE_ON)


class FrameworkLearning:
    """``_learn`` of `FrameworkPolicy` (its attributes: embedding, filters, MPC, steady-command gate, last z)."""

    def _learn(self, observation: Observation, rows: np.ndarray, step: MlpStepResult, mlp_on: bool, dmdc_on: bool,
               learning: bool, command: tuple[float, ...] | None = None) -> int:
        """Push the error into the embedding and run the finetuning that is on; return its StatusFlag bits.

        ``command`` is the operator command as plain floats, if the caller has it (as_floats).
        """
        if self.learning_kernel is not None:
            return self._learn_fused(observation, rows, step, mlp_on, dmdc_on, learning, command)
        return self._learn_unfused(observation, rows, step, mlp_on, dmdc_on, learning)

    def _learn_unfused(self, observation: Observation, rows: np.ndarray, step: MlpStepResult, mlp_on: bool,
                       dmdc_on: bool, learning: bool) -> int:
        """``_learn`` step by step: the oracle of ``_learn_fused`` and the numpy tick's path."""
        history = observation.history
        # du that drove z_{t-1} -> z_t: the commands executed over the last adapter period; the state
        # at t already carries the command for [t, t + dt), so the window ends one state earlier.
        window = slice(-self.period_states - 1, -1)
        executed = history.command_total[window] - history.command_operator[window]
        applied = np.add.reduce(executed, axis=0) / len(executed)  # .mean(axis=0), the same sum and divide
        z = self.embedding.push(step.error)
        learning = learning and not self.frozen_reason
        flags = int(StatusFlag.NONE if learning else StatusFlag.LEARNING_FROZEN)
        steady = self.steady_command.steady(observation.time_s, observation.command_operator)
        if mlp_on and learning:
            if steady:
                self.mlp.update(self.mlp_step.regressor_estimate(history, rows, step), observation.velocity)
            flags |= int(StatusFlag.MLP_FINETUNE_ON)
        if dmdc_on and self.embedding.ready and self.previous_z is not None and learning:
            if self.dmdc_filter.update(np.concatenate([self.previous_z, applied - self.previous_offset]), z):
                a_t, b_t = split_stacked_weights(self.dmdc_filter.weights, self.dmdc_model.state_dim)
                self.mpc.set_model(a_t.T, b_t.T)
            flags |= int(StatusFlag.DMDC_FINETUNE_ON)
        self.previous_z = z if self.embedding.ready else None
        self.previous_offset = self.offset
        return flags

    def _learn_fused(self, observation: Observation, rows: np.ndarray, step: MlpStepResult, mlp_on: bool,
                     dmdc_on: bool, learning: bool, command: tuple[float, ...] | None) -> int:
        """``_learn`` in one compiled call; the filters count their updates as the unfused path does."""
        history, mlp_filter, dmdc_filter = observation.history, self.mlp.filter, self.dmdc_filter
        learning = learning and not self.frozen_reason
        flags = NO_FLAGS if learning else FROZEN_FLAGS
        command = observation.command_operator if command is None else command
        steady = self.steady_command.steady(observation.time_s, command)
        mlp_update = mlp_on and learning and steady and not mlp_filter.frozen
        features, target = step.update if mlp_update else (NO_STATE, NO_STATE)
        self.embedding.count_push()  # the kernel pushes in place
        ready = self.embedding.ready
        previous_z = NO_STATE if self.previous_z is None else self.previous_z
        z, mlp_outcome, dmdc_outcome = self.learning_kernel.learn_step(
            history.command_total, history.command_operator, self.period_states,
            np.ascontiguousarray(step.error, dtype=np.float64), self.embedding.delays, ready, previous_z,
            self.previous_offset, dmdc_on and learning and not dmdc_filter.frozen, *dmdc_filter.compiled_arguments(),
            mlp_update, features, target, *mlp_filter.compiled_arguments(), *self.mpc.condensed_in_place(),
            self._dmdc_features)
        if mlp_outcome != self.learning_kernel.NOT_RUN:
            mlp_filter.count_compiled_update(mlp_outcome, features, target)
        if mlp_on and learning:
            flags |= MLP_FINETUNE_BIT
        if dmdc_outcome != self.learning_kernel.NOT_RUN and dmdc_filter.count_compiled_update(
                dmdc_outcome, self._dmdc_features, z):
            self.mpc.took_model()
        if dmdc_on and ready and self.previous_z is not None and learning:
            flags |= DMDC_FINETUNE_BIT
        self.previous_z = z if ready else None
        self.previous_offset = self.offset
        return flags
