"""The robot process's loop driver: one simulation tick, one published state, paced by the clock mode.

Each control tick: take the latest operator command, add the tape's delta_u (command mux), step
the simulation, publish robot_state_t with utime = simulation time and sequence = tick index.
Every ``adapter_period_s`` of robot time (a "lockstep point") the state is the one the adapter
answers. Clock modes:

- realtime: monotonic deadlines (``DeadlinePacer``); messages are handled while waiting in select.
  The operator watchdog runs here only (``robot_sim.operator_watchdog``): once an operator has
  spoken, a silence longer than ``safety.operator_timeout_s`` ramps the command to zero, drops and
  ignores tapes and publishes STATUS_OPERATOR_TIMEOUT until a command comes again.
- fast: no waiting; queued messages are handled once per tick.
- lockstep: at every lockstep point the loop waits, with a timeout, for the tape answering that
  state (and, with ``sync_operator``, for an operator command stamped at or after it); on a timeout
  it resends the state flagged RESENT, and after the resends it counts a miss and goes on with the
  operator command alone (the last tape plays out first). After ``max_consecutive_misses`` misses
  the adapter is taken as gone and the loop runs free until a tape arrives again. Messages are
  only handled at lockstep points, so a run with the same seed, adapter and timeline is
  deterministic. The wait polls for ``lockstep_poll_s`` before it sleeps in select
  (``robot_sim.lockstep_wait``). A lockstep point's state is known before its tick's control and
  physics (``Simulation.begin_step``), so it is sent then and the adapter computes its answer while
  they run (``finish_step``); a fall in them sends the state again, FALLEN, which the adapter takes
  as a repeat. Every other state is sent after its whole tick, as in the other modes.

The loop owns the clock (wall time for pacing and the round-trip figures only); the simulation
and the mux take robot time as an argument.
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import time
from collections.abc import Callable
from typing import ContextManager

import numpy as np

from robot_sim.command_mux import VALIDATION_FAILURES, CommandMux, CommandTape, TapeOutcome
from robot_sim.lcm_bridge import (ClockMode, OperatorCommand, RobotLink, encode_ground_truth, encode_state,
                                  state_flags)
from robot_sim.lockstep_wait import LockstepWait
from robot_sim.operator_watchdog import OperatorWatchdog
from robot_sim.pacing import DeadlinePacer
from robot_sim.robot_loop_config import RobotLoopConfig
from robot_sim.robot_loop_stats import LoopStats, progress_line
from robot_sim.safety import SafeMux, SafetyChecker
from robot_sim.simulation import RobotStatus, Simulation

MICROSECONDS_PER_SECOND = 1_000_000
ROUNDTRIP_PENDING_LIMIT = 50  # lockstep-point states remembered for the round-trip figure


class RobotLoop(LockstepWait):
    """Runs a simulation against LCM in one of the three clock modes."""

    def __init__(self, sim: Simulation, link_factory: Callable[..., RobotLink], mode: ClockMode,
                 config: RobotLoopConfig, ground_truth: bool = False, sync_operator: bool = False,
                 stop_requested: Callable[[], bool] = lambda: False, log: Callable[[str], None] = print,
                 shield: Callable[[], ContextManager[None]] = contextlib.nullcontext):
        self.sim, self.mode, self.config = sim, mode, config
        self._shield = shield  # wraps each simulation step (signals held back while native solvers run)
        self.ground_truth, self.sync_operator = ground_truth, sync_operator
        self._stop_requested, self._log = stop_requested, log
        self.dt_us = round(sim.control_dt * MICROSECONDS_PER_SECOND)
        self.ticks_per_answer = _whole_ticks(config.adapter_period_s, sim.control_dt)
        self.mux = CommandMux(config.command_mux)
        self.safety = SafeMux(self.mux, SafetyChecker(sim.scenario.safety))
        self.watchdog = OperatorWatchdog(sim.scenario.safety, enabled=mode is ClockMode.REALTIME)
        self.link = link_factory(on_operator=self._on_operator, on_tape=self._on_tape)
        self.stats = LoopStats()
        self._operator: OperatorCommand | None = None
        self._estop = False
        self._now_us = 0
        self._latest_answer = -1
        self._adapter_absent = False
        self._operator_absent = False
        self._published_at: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._roundtrips_reported = 0  # round trips already summarised in a progress line
        self._report_every_us = round(config.report_every_s * MICROSECONDS_PER_SECOND)

    # ---- incoming -------------------------------------------------------------------------
    def _on_operator(self, command: OperatorCommand) -> None:
        """Latest operator command wins; an e-stop latches; a tripped watchdog resumes."""
        self._operator = command
        self._operator_absent = False
        if self.watchdog.tripped:
            self._log(f"operator command again at {self._now_us / MICROSECONDS_PER_SECOND:.3f} s: resumed")
        self.watchdog.heard(self._now_us)
        if command.estop and not self._estop:
            self._estop = True
            self.sim.estop()
            self._log("operator e-stop: damped stand-down, tapes ignored; latched until the robot process restarts")

    def _on_tape(self, tape: CommandTape) -> None:
        """Offer a tape to the mux and note which state it answers."""
        first_answer = tape.answers_sequence > self._latest_answer
        if first_answer:
            self._latest_answer = tape.answers_sequence
            sent = self._published_at.pop(tape.answers_sequence, None)
            if sent is not None:
                self.stats.roundtrip_ms.append((time.perf_counter() - sent) * 1000.0)
        if self._adapter_absent:
            self._adapter_absent = False
            self._log(f"adapter back at robot time {self._now_us / MICROSECONDS_PER_SECOND:.3f} s")
        if self._estop or self.watchdog.tripped:
            return
        outcome = self.safety.offer(tape, self._now_us)  # None: ignored in safety fallback
        if outcome in VALIDATION_FAILURES or outcome in (TapeOutcome.FROM_FUTURE, TapeOutcome.STALE):
            self.link.record_rejected_tape(tape, outcome.value)

    # ---- the loop -------------------------------------------------------------------------
    def run(self, duration_s: float | None) -> LoopStats:
        """Run ``duration_s`` of robot time (None: until stopped), or until a fall or a stop request."""
        ticks = itertools.count() if duration_s is None else range(round(duration_s * MICROSECONDS_PER_SECOND /
                                                                           self.dt_us))
        pacer = DeadlinePacer(self.sim.control_dt, self.config.max_catch_up_ticks)
        overran = False
        started = time.perf_counter()
        pacer.start(time.monotonic())
        for tick in ticks:
            if self._stop_requested():
                self.stats.stopped_early = True
                break
            tick_started_s = time.monotonic()
            message = self._tick(tick, overran)
            if self.sim.fallen:
                self.stats.fell = True
                self.stats.fall_reason = str(self.sim.fall)
                break
            overran = self._after_tick(tick, message, pacer, tick_started_s)
        self.stats.wall_s = time.perf_counter() - started
        self.stats.robot_time_s = self.stats.ticks * self.sim.control_dt
        self.stats.pacing = pacer.stats
        self.stats.finish(self.mux, self.link)
        self.stats.operator_timeouts = self.watchdog.trips
        self.stats.operator_longest_silence_s = self.watchdog.longest_silence_us / MICROSECONDS_PER_SECOND
        return self.stats

    def _tick(self, tick: int, overran: bool):
        """Command, simulate and publish one control tick; returns the published message."""
        self._now_us = tick * self.dt_us
        if self.mode is ClockMode.FAST:
            self.link.handle(0.0)
        operator = self._operator_command()
        was_fallback = self.safety.fallback
        estimate = None if self.sim.state is None else self.sim.state.estimate  # checked before control
        playback = self.safety.command(operator, self._now_us, estimate)
        if self.safety.fallback != was_fallback:
            self._log_fallback()
        # A lockstep point's state goes out before the tick's control and physics, which run while the adapter
        # answers; it is known before them (a fall in them sends it again, FALLEN: the adapter answers a repeat).
        early = self.mode is ClockMode.LOCKSTEP and tick % self.ticks_per_answer == 0
        with self._shield():
            state = (self.sim.begin_step if early else self.sim.step)(operator, playback.delta_u)
        message = self._send_state(tick, state, playback, overran)
        if early:
            with self._shield():
                final = self.sim.finish_step()
            if final is not state:
                state, message = final, self._send_state(tick, final, playback, overran)
        # Sampled after the tick's physics, as the in-process records are (tools.pipeline.closed_loop), so both paths
        # score the same samples: the true state 2 ms after the estimate under the same utime.
        if self.ground_truth:
            # the simulator's external trunk force and torque (world frame) and gravity
            self.link.publish_ground_truth(encode_ground_truth(self.sim.ground_truth(), message.utime, tick,
                                                               *self.sim.plant.disturbance()))
        self.stats.count_tick(playback, state)
        self.stats.safety_fallback_ticks += self.safety.fallback
        self.stats.operator_timeout_ticks += self.watchdog.tripped
        every_us = self._report_every_us
        if every_us > 0 and self._now_us % every_us == 0:
            recent = self.stats.roundtrip_ms[self._roundtrips_reported:]
            self._roundtrips_reported = len(self.stats.roundtrip_ms)
            self._log(progress_line(state, playback, recent))
        return message

    def _send_state(self, tick: int, state, playback, overran: bool):
        """Encode and publish the state of ``tick``; returns the message."""
        utime = round(state.time_s * MICROSECONDS_PER_SECOND)
        if utime != self._now_us:
            raise RuntimeError(f"simulation time {state.time_s} s does not match tick {tick} ({self._now_us} us)")
        status = _status(self.sim.fallen, self._estop, self.safety.fallback, self.watchdog.tripped)
        message = encode_state(state, utime, tick, playback, self.mode, state_flags(playback, overrun=overran),
                               status)
        if tick % self.ticks_per_answer == 0:
            self._published_at[tick] = time.perf_counter()
            if len(self._published_at) > ROUNDTRIP_PENDING_LIMIT:
                self._published_at.popitem(last=False)
        self.link.publish_state(message)
        return message

    def _operator_command(self) -> np.ndarray:
        """The operator command of this tick: zero before any and after an e-stop; the watchdog's ramp when silent."""
        operator = np.zeros(3) if (self._operator is None or self._estop) else self._operator.command
        was_tripped = self.watchdog.tripped
        operator = self.watchdog.command(operator, self._now_us)
        if self.watchdog.tripped:
            self.mux.reset()  # tapes are ignored while the operator is silent
            if not was_tripped:
                self._log(f"no operator command for {self.watchdog.timeout_us / MICROSECONDS_PER_SECOND:g} s at "
                          f"{self._now_us / MICROSECONDS_PER_SECOND:.3f} s: ramping the command to zero, tapes "
                          f"ignored, until the operator sends again")
        return operator

    def _log_fallback(self) -> None:
        """One line when the robot enters or leaves safety fallback."""
        now_s = self._now_us / MICROSECONDS_PER_SECOND
        if self.safety.fallback:
            self.stats.safety_fallbacks += 1
            self._log(f"safety fallback at {now_s:.3f} s: {self.safety.checker.reason.value}; tapes ignored")
        else:
            self._log(f"safety fallback cleared at {now_s:.3f} s: tapes played again")

    def _after_tick(self, tick: int, message, pacer: DeadlinePacer, started_s: float) -> bool:
        """Lockstep wait or real-time pacing after a published tick; returns whether it overran."""
        if self.mode is ClockMode.LOCKSTEP and tick % self.ticks_per_answer == 0:
            self._lockstep_wait(message, first=tick == 0)
        if self.mode is not ClockMode.REALTIME:
            return False
        start_next_s, overran = pacer.finish_tick(time.monotonic(), started_s)
        self._wait_until(start_next_s)
        return overran

    def _wait_until(self, monotonic_s: float) -> None:
        """Handle messages in select until ``monotonic_s`` (no busy loop); at least one poll."""
        self.link.handle(0.0)
        while not self._stop_requested():
            remaining_s = monotonic_s - time.monotonic()
            if remaining_s <= 0.0:
                return
            self.link.handle(remaining_s)


def _status(fallen: bool, estop: bool, fallback: bool, operator_timeout: bool = False) -> RobotStatus | None:
    """The published status when the loop overrides the simulation's: fallen, e-stop, operator timeout, fallback."""
    if fallen:
        return RobotStatus.FALLEN
    if estop:
        return RobotStatus.ESTOP
    if operator_timeout:
        return RobotStatus.OPERATOR_TIMEOUT
    return RobotStatus.SAFETY_FALLBACK if fallback else None


def _whole_ticks(period_s: float, control_dt_s: float) -> int:
    """Control ticks in one adapter period, or ValueError naming both."""
    ratio = period_s / control_dt_s
    if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"adapter period {period_s} s is not a whole number of control ticks of {control_dt_s} s")
    return int(round(ratio))
