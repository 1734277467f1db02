"""The paper's adaptation framework as an adapter policy (Algorithm 1, lines 3 and 4).

Each 50 Hz tick: the MLP estimates the steady-state velocity v_ss from the operator command and
contact-phase history (100 Hz, 100 ms); the error e = v_ss - v enters the delay embedding z; the
DMDc model is finetuned on the transition (z_{t-1}, du_{t-1}) -> z_t (eqs. 3-5), the MLP's last
layer on the measured velocity (eq. 6, paired with the operator command's features and the tape's
pretrained effect removed, once the operator command has settled: adapter.mlp_finetune); the
DMDc-MPC returns the du tape for the next H_mpc steps.

What the DMDc-MPC regulates to once the MLP is finetuned (``reference``). The finetuned MLP is a
model of the plant: the steady state the robot now reaches for an executed command. ``nominal``
(default) keeps it as that model and regulates to the steady state the operator's command gives on
the nominal robot (the pretrained estimate): it inverts the learned map for the steady-state
offset du_ss with v_ss_learned(u + du_ss) = v_ss_pretrained(u), and the MPC regulates the error
about that operating point, e = v_ss_learned(u + du_ss) - v, in the input du - du_ss (the DMDc
model is linear, so the equilibrium shift changes neither A nor B). Under a load du_ss undoes the
learnt slow-down; under a swaying disturbance it counteracts the learnt sway. ``learned`` (the
first implementation) regulates to the learned steady state of the operator's command,
e = v_ss_learned(u) - v: it stabilises the robot about whatever the MLP has learnt, a load's
slow-down included. Before any MLP update both are the same policy, bit for bit.

Three policies share this class: `mlp` (estimate only, zero tape), `mpc` (pretrained models) and
`mpc+finetune`. With `follow_switches` the operator's switches turn the MPC and each finetuning on
and off during a run (the paper's Figure 4 run). Safety: a NaN or infinity anywhere, or an error
beyond `max_error`, gives a zero tape, freezes learning and is reported (`adapter.safety`); the
filters bound their covariance; tapes are clipped to the MPC's box limits; and the do-no-harm guard
(`adapter.harm_guard`) fades the tape to zero and freezes learning while the tape is hurting.
"""

from __future__ import annotations

import functools

import numpy as np

from adapter.delay_embedding import DelayEmbedding
from adapter.dmdc import load_dmdc, rls_initial_covariance
from adapter.command_change import CommandChangeWatch, as_floats
from adapter.dmdc_mpc import MpcStatus, build_dmdc_mpc
from adapter.framework_config import FrameworkConfig, SteadyStateEstimates
from adapter.framework_learning import FrameworkLearning
from adapter.framework_mlp import STATE_GAP_TOLERANCE_S, MlpStep
from adapter import kernels
from adapter.harm_guard import GuardDecision, GuardReason
from adapter.harm_guard_fast import FastHarmGuard, build_harm_guard
from adapter.mlp_finetune import COMMAND_CHANGE_TOLERANCE, FinetunedSteadyStateEstimator, SteadyCommandGate
from adapter.mlp_windows import MLP_RATE_HZ, HistoryWindow
from adapter.policy import (COMMAND_SIZE, AdapterMode, FilterFigures, Observation, PolicyOutput, PolicyStatus,
                            StatusFlag, TapeSource)
from adapter.rls import RecursiveLeastSquares
from adapter.safety import AdapterSafety, SafetyFault
from adapter.mlp_numpy import load_mlp_numpy
from common.timing import ROBOT_RATE_HZ

DEFAULT_DELAYS = 10  # N_e when no DMDc model is loaded (estimate-only policy)
# guard reason -> status flag, as plain ints (enum arithmetic costs microseconds a tick)
GUARD_BITS = tuple((int(reason), int(flag)) for reason, flag in (
    (GuardReason.SETTLING, StatusFlag.GUARD_SETTLING), (GuardReason.CHATTER, StatusFlag.GUARD_CHATTER),
    (GuardReason.ERROR_GROWTH, StatusFlag.GUARD_ERROR_GROWTH), (GuardReason.ATTITUDE, StatusFlag.GUARD_ATTITUDE),
    (GuardReason.SLIP, StatusFlag.GUARD_SLIP)))
# every combination of guard reasons -> its status flag bits (one lookup a tick instead of five tests)
GUARD_FLAGS = tuple(sum(flag for reason, flag in GUARD_BITS if bits & reason)
                    for bits in range(sum(int(reason) for reason in GuardReason) + 1))
DISENGAGED_BITS = int(StatusFlag.GUARD_DISENGAGED | StatusFlag.LEARNING_FROZEN)
status_flags = functools.cache(StatusFlag)  # flag bits -> StatusFlag, each built once (the enum call is slow)


class FrameworkPolicy(FrameworkLearning):
    """MLP steady-state estimate, DMDc error model, DMDc-MPC and recursive finetuning."""

    def __init__(self, config: FrameworkConfig):
        self.config = config
        network, _ = load_mlp_numpy(config.mlp_model)  # no torch at run time
        self.history_steps = network.config.history_steps
        self.mlp = FinetunedSteadyStateEstimator(network, config.mlp_filter)
        self.steady_command = SteadyCommandGate(config.mlp_filter.settle_s)
        self.command_change = CommandChangeWatch(config.mpc.command_change_hold_s, COMMAND_CHANGE_TOLERANCE)
        self.max_offset = np.asarray(config.mpc.max_offset, dtype=float)  # the MPC's |du| box, for du_ss and the tape
        self.needs_dmdc = config.use_mpc or config.dmdc_finetune or config.follow_switches
        self.dmdc_model = load_dmdc(config.dmdc_model) if self.needs_dmdc else None
        n_delays = self._check_dmdc() if self.needs_dmdc else DEFAULT_DELAYS
        self.embedding = DelayEmbedding(n_delays, COMMAND_SIZE)
        self.window = HistoryWindow(self.history_steps)
        self.stride = int(round(ROBOT_RATE_HZ / MLP_RATE_HZ))
        self.period_s = config.mpc.step_s  # the adapter period the DMDc model steps at
        self.period_states = int(round(ROBOT_RATE_HZ * self.period_s))
        self.safety = AdapterSafety({"error": config.max_error})
        self.mlp_step = MlpStep(self.mlp, self.safety, config, self.max_offset)
        self.guard = build_harm_guard(config.harm_guard, self.max_offset, config.mpc.step_s, config.compiled)
        self.kernels_pending = config.compiled  # the numpy path runs until the kernels are in (adapter.kernels)
        self.learning_kernel = None  # adapter.tick_kernel once the fused tick's kernels are in (FrameworkLearning)
        if kernels.loads_at_once():  # else the first tick starts the loader, once the process has its scheduling
            self._take_kernels()
        self.reset()

    def _take_kernels(self) -> None:
        """Move the MLP, the filters and the MPC onto the compiled kernels once they are loaded."""
        loaded = kernels.request() if self.kernels_pending else None
        if loaded is None:
            return
        self.mlp.use_kernels(loaded.mlp, loaded.rls)
        if self.needs_dmdc:
            self.dmdc_filter.use_kernel(loaded.rls.rls_update)
            self.mpc.use_kernels(loaded.mpc, loaded.warm)
        if isinstance(self.guard, FastHarmGuard):
            self.guard.use_kernel(loaded.guard)
        if self.config.fused and self.needs_dmdc:  # the fused steps go together (the estimate-only policy needs none)
            self.mlp_step.use_kernel(loaded.tick)
            self.learning_kernel = loaded.tick
            self.mpc.use_step_kernel(loaded.tick)
            # the learning kernel's DMDc features (z_{t-1}, du), written each tick
            self._dmdc_features = np.empty(self.dmdc_model.state_dim + self.dmdc_model.input_dim)
        self.kernels_pending = False

    def _check_dmdc(self) -> int:
        """Build the DMDc filter and MPC; return the number of delays of the model's embedding."""
        n, m = self.dmdc_model.state_dim, self.dmdc_model.input_dim
        if m != COMMAND_SIZE or n % COMMAND_SIZE:
            raise ValueError(f"{self.config.dmdc_model}: DMDc sizes n={n}, m={m} do not fit [wz, vx, vy] "
                             "errors; refit it with python -m tools.pipeline.fit_dmdc")
        self.dmdc_filter = RecursiveLeastSquares(
            self.dmdc_model.stacked_weights(),
            rls_initial_covariance(self.dmdc_model, "gram", self.config.dmdc_covariance_scale),
            self.config.dmdc_filter)
        self.mpc = build_dmdc_mpc(self.dmdc_model, self.config.mpc)
        return n // COMMAND_SIZE

    def reset(self) -> None:
        """Forget the run: histories, filters back to the shipped models."""
        self.mlp.filter.reset()
        self.steady_command.reset()
        self.command_change.reset()
        if self.needs_dmdc:
            self.dmdc_filter.reset()
            self.mpc.set_model(self.dmdc_model.A, self.dmdc_model.B)
        self.embedding.reset()
        self.guard.reset()
        self.previous_z: np.ndarray | None = None
        self.previous_time_s: float | None = None
        self.frozen_reason = ""
        self.offset = np.zeros(COMMAND_SIZE)  # du_ss of this tick
        self.previous_offset = np.zeros(COMMAND_SIZE)  # du_ss of the tape that drove the last transition

    # ---- one tick --------------------------------------------------------------------------
    def act(self, observation: Observation) -> PolicyOutput:
        """The tape answering one observation (the kernels, once loaded, take over after a tick: not before the first)."""
        output = self._tick(observation)
        if self.kernels_pending:
            self._take_kernels()
        return output

    def _tick(self, observation: Observation) -> PolicyOutput:
        """``act`` on the current path."""
        use_mpc, mlp_on, dmdc_on = self._switches(observation)
        history = observation.history
        if not observation.robot_ok:
            return self._hold(AdapterMode.SAFETY_HOLD)
        step = self.mlp_step.run(history, observation.time_s, observation.velocity, self.offset, mlp_on)
        if step is None:  # the MLP's history is not there yet
            return self._hold(AdapterMode.WARMING_UP)
        self._check_period(observation.time_s)
        rows = step.rows
        self.offset = step.offset
        if step.fault is not None:
            return self._freeze(step.fault)
        error = step.error
        command = as_floats(observation.command_operator)  # once for the steady-command gate and the change watch
        flags = self._learn(observation, rows, step, mlp_on, dmdc_on, not (use_mpc and not self.guard.engaged), command)
        tape, source, solve_ms = None, TapeSource.ZERO, 0.0
        reason = self.frozen_reason
        if use_mpc and self.embedding.ready:
            changing = self.command_change.changing(observation.time_s, command)
            # in the input du - du_ss, from the offset playing now (du_0 replaces it one tick on)
            result, played = self.mpc.solve_step(self.previous_z, history.command_total, history.command_operator,
                                                 self.offset, changing)
            solve_ms = result.solve_time_s * 1e3
            if result.status == MpcStatus.SOLVED:
                tape, source = played, TapeSource.DMDC_MPC
            else:
                flags |= int(StatusFlag.SOLVER_FAILED)
        if tape is None:  # no MPC tape this tick
            tape = np.zeros((self.config.mpc.horizon_steps, COMMAND_SIZE))
        if self.needs_dmdc:  # the guard watches even while the MPC is switched off
            decision = self.guard.update(observation.time_s, tape, error, observation.rpy, history.velocity,
                                         history.time_s)
            if use_mpc:
                tape, source, flags = self._apply_guard(decision, tape, source, flags)
                reason = decision.text or reason
        mode = AdapterMode.ADAPTING if source == TapeSource.DMDC_MPC else AdapterMode.ESTIMATING
        if use_mpc and not self.guard.engaged and source == TapeSource.ZERO:
            mode = AdapterMode.SAFETY_HOLD
        dmdc_gain = self.dmdc_filter.last_gain_norm if self.needs_dmdc else 0.0
        status = PolicyStatus(mode, status_flags(flags), step.reference, error, solve_ms, self.mlp.filter.last_gain_norm,
                              dmdc_gain, self._filter_figures(), reason)
        return PolicyOutput(tape, status, source)

    def steady_state_estimates(self, observation: Observation) -> SteadyStateEstimates | None:
        """The MLP's estimates for ``observation`` without learning or acting (None while histories fill)."""
        history = observation.history
        rows = self.mlp_step.rows(history.time_s, observation.time_s)
        if rows is None:
            return None
        contacts = history.contact_phase[rows]
        operator = self.mlp.estimate_for(history.command_operator[rows], contacts)
        executed = self.mlp.estimate_for(history.command_total[rows], contacts)
        reference = self.mlp.estimate_for(history.command_operator[rows] + self.offset, contacts).velocity
        pairing = self.config.mlp_filter.regressor
        fitted = executed.velocity if pairing == "executed" else operator.velocity
        target = observation.velocity.copy()
        if pairing == "compensated":
            target += operator.pretrained_velocity - executed.pretrained_velocity
        return SteadyStateEstimates(operator.velocity, executed.velocity, reference, self.offset.copy(), fitted, target)

    def _apply_guard(self, decision: GuardDecision, tape: np.ndarray, source: TapeSource,
                     flags: int) -> tuple[np.ndarray, TapeSource, int]:
        """The tape scaled by the guard's gains, and the guard's flags (StatusFlag bits)."""
        flags |= GUARD_FLAGS[decision.reasons]
        if not decision.engaged:
            flags |= DISENGAGED_BITS
        tape, nonzero = self.guard.apply(decision, tape)
        if not nonzero:
            return np.zeros_like(tape), TapeSource.ZERO, flags
        return tape, source, flags

    def _switches(self, observation: Observation) -> tuple[bool, bool, bool]:
        """Whether the MPC and each finetuning run this tick."""
        if self.config.follow_switches:
            s = observation.switches
            return s.adaptation_enable, s.mlp_finetune, s.dmdc_finetune
        return self.config.use_mpc, self.config.mlp_finetune, self.config.dmdc_finetune

    def _check_period(self, now_s: float) -> None:
        """Forget the last transition when this tick does not follow it by one adapter period (within one robot
        state: a tick whose boundary state was lost comes on the next one)."""
        previous, self.previous_time_s = self.previous_time_s, now_s
        if previous is None or abs(now_s - previous - self.period_s) > STATE_GAP_TOLERANCE_S:
            self.previous_z = None
            if previous is not None:
                self.embedding.reset()  # z would span a gap in time

    def _filter_figures(self) -> FilterFigures:
        """Covariance traces and weight norms of the filters, for the status."""
        mlp = self.mlp.filter
        if not self.needs_dmdc:
            return FilterFigures(mlp.covariance_trace, 0.0, mlp.weight_norm, 0.0)
        dmdc = self.dmdc_filter
        return FilterFigures(mlp.covariance_trace, dmdc.covariance_trace, mlp.weight_norm, dmdc.weight_norm)

    def _hold(self, mode: AdapterMode) -> PolicyOutput:
        """A zero tape while histories fill or the robot is not walking."""
        self.previous_z = None
        self.previous_time_s = None
        self.embedding.reset()
        status = PolicyStatus(mode=mode, filters=self._filter_figures())
        return PolicyOutput(np.zeros((self.config.mpc.horizon_steps, COMMAND_SIZE)), status)

    def _freeze(self, fault: SafetyFault) -> PolicyOutput:
        """Zero tape, learning frozen for the rest of the run, and say why."""
        self.frozen_reason = fault.reason
        self.previous_z = None
        self.embedding.reset()
        status = PolicyStatus(mode=AdapterMode.SAFETY_HOLD, flags=fault.flag | StatusFlag.LEARNING_FROZEN,
                              filters=self._filter_figures(), reason=fault.reason)
        return PolicyOutput(np.zeros((self.config.mpc.horizon_steps, COMMAND_SIZE)), status)
