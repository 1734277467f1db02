"""The adapter's 50 Hz loop, driven by the robot's states rather than by a clock of its own.

Every state received goes into the history; the first state of each adapter period (see
``adapter.answering``) is answered: the policy runs on an ``Observation`` and the loop publishes
a command_tape_t answering that state plus an adapter_status_t. A repeated state (lockstep resend)
gets the same tape bytes again and the policy is not called. While no state arrives the loop
publishes a WAITING status every ``waiting_status_period_s`` so monitors see it alive. With
``sync_operator`` and a lockstep robot, a tick first waits (bounded) for the operator command
stamped at the state's robot time, so the operator's switches are deterministic too.
Wall-clock time is read here only to measure tick time and period jitter and to pace idling.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from typing import ContextManager
from dataclasses import dataclass

import numpy as np

from common.timing import ADAPTER_PERIOD_S
from adapter.adapter_stats import AdapterStats
from adapter.answering import AnswerSchedule, Arrival, HistoryBuffer
from adapter.lcm_bridge import (REPEATED_STATE_FLAG, AdapterLink, OperatorSample, RobotStateSample, StatusReport,
                                encode_status, encode_tape)
from adapter.policy import (COMMAND_SIZE, AdapterMode, Observation, OperatorSwitches, Policy, PolicyOutput,
                            PolicyStatus, StatusFlag, TapeSource)

MICROSECONDS_PER_SECOND = 1_000_000
MS_PER_S = 1000.0
IDLE_WAIT_S = 0.1  # longest select wait, so stop requests are seen promptly


PERIOD_TOLERANCE_S = 1e-9  # policy and loop periods closer than this are the same


@dataclass(frozen=True)
class AdapterLoopConfig:
    """Timing of the adapter process (section ``adapter_process`` of a link profile)."""

    period_s: float = ADAPTER_PERIOD_S  # one tape per this much robot time; also each tape step's length
    history_s: float = 0.4  # robot time of recent states kept for the observation (MLP histories up to H = 39)
    robot_rate_hz: float = 500.0  # state rate, to size the history
    restart_gap_s: float = 1.0  # a jump back in robot time larger than this is a robot restart
    operator_sync_timeout_s: float = 0.05  # longest wait for the operator at one tick
    waiting_status_period_s: float = 0.5  # WAITING status while no state arrives
    receive_buffer_bytes: int = 2_097_152  # LCM recv_buf_size (the robot may run faster than real time)


class AdapterLoop:
    """Answers robot states with the policy's tapes."""

    def __init__(self, policy: Policy, link_factory: Callable[..., AdapterLink], config: AdapterLoopConfig,
                 sync_operator: bool = False, stop_requested: Callable[[], bool] = lambda: False,
                 log: Callable[[str], None] = print,
                 shield: Callable[[], ContextManager[None]] = contextlib.nullcontext,
                 before_lockstep: Callable[[], object] | None = None):
        policy_period_s = getattr(policy, "period_s", config.period_s)
        if abs(policy_period_s - config.period_s) > PERIOD_TOLERANCE_S:
            raise ValueError(f"the policy steps at {policy_period_s} s but the adapter loop answers every "
                             f"{config.period_s} s; set adapter_process.period_s in the link profile to the "
                             f"policy's period (its DMDc model was fitted at that step)")
        self.policy, self.config, self.sync_operator = policy, config, sync_operator
        self._shield = shield  # wraps each policy call (signals held back while native solvers run)
        self._before_lockstep = before_lockstep  # called once, before the first answer to a lockstep robot
        self._stop_requested, self._log = stop_requested, log
        self.schedule = AnswerSchedule(round(config.period_s * MICROSECONDS_PER_SECOND),
                                       round(config.restart_gap_s * MICROSECONDS_PER_SECOND))
        self.history = HistoryBuffer(max(1, round(config.history_s * config.robot_rate_hz)))
        self.stats = AdapterStats(config.period_s)
        self._pending: collections.deque[tuple[RobotStateSample, float]] = collections.deque()
        self.link = link_factory(on_state=self._on_state, on_operator=self._on_operator)
        self._operator: OperatorSample | None = None
        self._operator_absent = False
        self._last_tape: bytes | None = None
        self._last_status = PolicyStatus(mode=AdapterMode.WAITING)
        self._tape_sequence = 0
        self._status_sequence = 0
        self._last_state_wall = -np.inf
        self._last_waiting_wall = -np.inf
        self.policy.reset()

    def _on_state(self, sample: RobotStateSample) -> None:
        """Queue a state with its arrival time (processed in order by ``run``)."""
        self._pending.append((sample, time.perf_counter()))

    def _on_operator(self, sample: OperatorSample) -> None:
        """Keep the latest operator command."""
        self._operator = sample
        self._operator_absent = False

    def run(self, duration_s: float | None = None) -> AdapterStats:
        """Serve until stopped (or ``duration_s`` of wall time)."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop_requested() and (end is None or time.monotonic() < end):
            self.serve_once(IDLE_WAIT_S)
        self.stats.finish(self.schedule, self.link)
        return self.stats

    def serve_once(self, timeout_s: float) -> None:
        """Handle queued messages (waiting up to ``timeout_s`` for one) and process every state received."""
        self.link.handle(0.0 if self._pending else timeout_s)
        while self._pending and not self._stop_requested():
            self._process(*self._pending.popleft())
        self._publish_waiting_if_idle()

    def _process(self, sample: RobotStateSample, received_s: float) -> None:
        """Handle one received state according to what it means."""
        self._last_state_wall = received_s
        arrival = self.schedule.classify(sample)
        self.stats.arrivals[arrival] += 1
        if arrival is Arrival.OUT_OF_ORDER:
            self.link.record_rejected_state(sample, arrival.value)
            return
        if arrival is Arrival.REPEAT:
            if self._last_tape is not None:
                self.link.publish_tape(self._last_tape)
            self._publish_status(sample.sequence, sample.velocity, self._last_status, received_s, REPEATED_STATE_FLAG)
            return
        if arrival is Arrival.RESTART:
            self._log(f"robot restarted (state {sample.sequence} at {sample.utime * 1e-6:.3f} s): policy reset")
            self.policy.reset()
            self.history.clear()
        self.history.append(sample)
        if arrival in (Arrival.NEW_TICK, Arrival.RESTART):
            self._answer(sample, received_s)

    def _answer(self, sample: RobotStateSample, received_s: float) -> None:
        """Run the policy on ``sample`` and publish its tape and the status."""
        if sample.lockstep and self._before_lockstep is not None:
            prepare, self._before_lockstep = self._before_lockstep, None
            prepare()  # the robot waits for this answer: finish what would otherwise happen mid-run
        if self.sync_operator and sample.lockstep:
            self._wait_for_operator(sample.utime)
        observation = self._observation(sample)
        with self._shield():
            output = self._checked(self.policy.act(observation))
        self._tape_sequence += 1
        tape = encode_tape(time.time_ns() // 1000, self._tape_sequence, sample, self.config.period_s, output.tape,
                           int(output.source))
        self.link.publish_tape(tape)
        self._last_tape = tape
        self._last_status = output.status
        self.stats.record_tick(time.perf_counter(), received_s)
        self._publish_status(sample.sequence, sample.velocity, output.status, received_s)

    def _checked(self, output: PolicyOutput) -> PolicyOutput:
        """The policy's output, or a zero tape flagged NAN_SEEN when its tape is not finite."""
        tape = np.asarray(output.tape, dtype=float)
        if tape.ndim != 2 or tape.shape[1] != COMMAND_SIZE:
            raise ValueError(f"policy tape must have shape (H, {COMMAND_SIZE}), got {tape.shape}")
        if math.isfinite(sum(tape.ravel().tolist())) or np.isfinite(tape).all():  # finite sum: all finite
            return output
        self.stats.non_finite_tapes += 1
        self._log("policy returned a non-finite tape: zero tape sent")
        status = dataclasses.replace(output.status, flags=output.status.flags | StatusFlag.NAN_SEEN)
        return PolicyOutput(np.zeros_like(tape), status, TapeSource.ZERO)

    def _observation(self, sample: RobotStateSample) -> Observation:
        """What the policy sees of ``sample``."""
        operator = self._operator
        switches = OperatorSwitches() if operator is None else OperatorSwitches(
            operator.adaptation_enable, operator.mlp_finetune, operator.dmdc_finetune, operator.estop)
        return Observation(sample.utime / MICROSECONDS_PER_SECOND, sample.sequence, sample.command_operator,
                           sample.command_total, sample.contact_phase, sample.velocity, sample.rpy, switches,
                           sample.status_ok, self.history.history())

    def _wait_for_operator(self, utime: int) -> None:
        """Wait, bounded, until the operator's latest command is stamped at or after ``utime``."""
        deadline_s = time.monotonic() + self.config.operator_sync_timeout_s
        while not self._operator_absent and (self._operator is None or self._operator.utime < utime):
            remaining_s = deadline_s - time.monotonic()
            if remaining_s <= 0.0 or self._stop_requested():
                self.stats.operator_late += 1
                self._operator_absent = True
                return
            self.link.handle(remaining_s)

    def _publish_status(self, answers_sequence: int, measured: np.ndarray, status: PolicyStatus, received_s: float,
                        extra_flags: int = 0) -> None:
        """adapter_status_t for this tick (``received_s``: arrival of the state, for the tick time)."""
        report = StatusReport(
            answers_sequence, status.velocity_steady_state, measured, status.error, status.solve_time_ms,
            (time.perf_counter() - received_s) * MS_PER_S, status.mlp_gain_norm, status.dmdc_gain_norm,
            status.filters, int(status.mode), int(status.flags) | extra_flags,
            self.stats.decode_errors(self.link), self.stats.rejected(self.link), self.schedule.sequence_gaps,
            self.stats.overruns)
        self._status_sequence += 1
        self.link.publish_status(encode_status(time.time_ns() // 1000, self._status_sequence, report))

    def _publish_waiting_if_idle(self) -> None:
        """A WAITING status every ``waiting_status_period_s`` while no state arrives."""
        now = time.perf_counter()
        period = self.config.waiting_status_period_s
        if now - self._last_state_wall < period or now - self._last_waiting_wall < period:
            return
        self._last_waiting_wall = now
        self._publish_status(-1, np.zeros(3), PolicyStatus(mode=AdapterMode.WAITING), now)
