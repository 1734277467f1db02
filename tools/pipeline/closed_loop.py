"""Robot and adapter policy in one process, wired as over LCM but without the wire.

The robot side plays tapes through the same `CommandMux` and safety checker (`robot_sim.safety.SafeMux`,
limits from the scenario) as the robot process, and the adapter side
builds the same `Observation` as the adapter loop, so an in-process run is the lockstep two-process
run minus LCM: deterministic, and fast enough for data collection, experiments and tests. The
policy never sees ground truth; the recorder keeps it for plots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from common.timing import ADAPTER_PERIOD_S
from adapter.answering import HistoryBuffer
from adapter.policy import Observation, OperatorSwitches, Policy, PolicyOutput
from robot_sim.command_mux import CommandMux, CommandMuxConfig, CommandTape
from robot_sim.recording import true_velocity_components
from robot_sim.batched_simulation import BatchedSimulation
from robot_sim.safety import SafeMux, SafetyChecker
from robot_sim.simulation import RobotStatus, Simulation

ADAPTER_PERIOD_TICKS = 10  # 20 ms of 2 ms control ticks: 50 Hz
HISTORY_STATES = 200  # 0.4 s at 500 Hz, as the adapter process keeps (MLP histories up to H = 39)
MICROSECONDS = 1_000_000

CommandSchedule = Callable[[float], tuple[np.ndarray, OperatorSwitches]]


@dataclass
class _Sample:
    """The fields of a robot state that the adapter history keeps."""

    utime: int
    command_operator: np.ndarray
    command_total: np.ndarray
    contact_phase: np.ndarray
    velocity: np.ndarray


COLUMNS = ("time_s", "u_wz", "u_vx", "u_vy", "du_wz", "du_vx", "du_vy", "v_wz", "v_vx", "v_vy",
           "true_wz", "true_vx", "true_vy", "vss_wz", "vss_vx", "vss_vy", "e_wz", "e_vx", "e_vy",
           "mode", "mlp_gain", "dmdc_gain", "solve_ms", "flags")  # flags: the policy's StatusFlag bits


@dataclass
class RunRecord:
    """One row per adapter tick (50 Hz) of a run."""

    rows: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """Columns as arrays, by the names in COLUMNS."""
        data = np.array(self.rows, dtype=float).reshape(-1, len(COLUMNS))
        return {name: data[:, i] for i, name in enumerate(COLUMNS)}


@dataclass(frozen=True)
class ConstantCommand:
    """A schedule that holds one command (picklable, so it can be sent to a worker process)."""

    command: np.ndarray
    switches: OperatorSwitches = OperatorSwitches()

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at any time."""
        return self.command, self.switches


def constant_command(command, switches: OperatorSwitches = OperatorSwitches()) -> CommandSchedule:
    """A schedule that holds one command."""
    return ConstantCommand(np.asarray(command, dtype=float), switches)


class ClosedLoop:
    """The adapter side of one robot in an in-process run: mux and safety checker, history, policy, record."""

    def __init__(self, sim: Simulation, policy: Policy, schedule: CommandSchedule,
                 extra_delta: Callable[[float], np.ndarray] | None = None, mux_config: CommandMuxConfig | None = None):
        self.mux = SafeMux(CommandMux(mux_config), SafetyChecker(sim.scenario.safety))
        self.history = HistoryBuffer(HISTORY_STATES)
        self.policy, self.schedule, self.extra_delta = policy, schedule, extra_delta
        policy.reset()
        self.record, self.tape_number = RunRecord(), 0

    def command(self, t: float, estimate) -> tuple[np.ndarray, np.ndarray]:
        """The operator command and the delta (tape, plus the scripted perturbation) for the tick at time t."""
        command, self.switches = self.schedule(t)
        delta = self.mux.command(command, int(round(t * MICROSECONDS)), estimate).delta_u
        if self.extra_delta is not None:
            delta = delta + self.extra_delta(t)
        self.operator = command
        return command, delta

    def observe(self, tick: int, state, sim: Simulation) -> bool:
        """Take the state the tick published (the policy acts every adapter period); True when the robot fell."""
        est = state.estimate
        velocity = np.array([est.omega_world[2], est.velocity_body[0], est.velocity_body[1]])
        utime = int(round(state.time_s * MICROSECONDS))
        self.history.append(_Sample(utime, state.command_operator, state.command_total, state.contact_phase, velocity))
        if sim.fallen:
            return True
        if tick % ADAPTER_PERIOD_TICKS:
            return False
        observation = Observation(state.time_s, tick, state.command_operator, state.command_total,
                                  state.contact_phase, velocity, est.rpy, self.switches,
                                  state.status == RobotStatus.OK and not self.mux.fallback, self.history.history())
        output: PolicyOutput = self.policy.act(observation)
        self.tape_number += 1
        self.mux.offer(CommandTape(self.tape_number, tick, utime, ADAPTER_PERIOD_S, output.tape, int(output.source)),
                       int(round(sim.time_s * MICROSECONDS)))
        s = output.status
        self.record.rows.append((state.time_s, *self.operator, *(state.command_total - state.command_operator),
                                 *velocity, *true_velocity_components(sim), *s.velocity_steady_state, *s.error,
                                 int(s.mode), s.mlp_gain_norm, s.dmdc_gain_norm, s.solve_time_ms, int(s.flags)))
        return False


def run_closed_loop(sim: Simulation, policy: Policy, schedule: CommandSchedule, duration_s: float,
                    extra_delta: Callable[[float], np.ndarray] | None = None,
                    mux_config: CommandMuxConfig | None = None) -> tuple[RunRecord, bool]:
    """Run from the current (stood-up) state; return the 50 Hz record and whether the robot fell.

    ``extra_delta(t)`` adds a scripted command perturbation on top of the tape (DMDc data kicks); it
    stands for the operator's command, so it is added after the safety checker, which trusts the operator.
    In safety fallback the policy sees the robot as not OK, as the adapter process does.
    """
    loop = ClosedLoop(sim, policy, schedule, extra_delta, mux_config)
    for tick in range(int(round(duration_s / sim.control_dt))):
        command, delta = loop.command(sim.time_s, sim.state.estimate)
        state = sim.step(command, delta)
        if loop.observe(tick, state, sim):
            return loop.record, True
    return loop.record, False


def run_closed_loops_batched(batch: BatchedSimulation, loops: list[ClosedLoop],
                             duration_s: float) -> list[tuple[RunRecord, bool]]:
    """`run_closed_loop` for robot i of a started batch with loops[i], all stepped together; the same records."""
    count = len(loops)
    states = [batch.simulations[i].state for i in range(count)]
    fell, running = [False] * count, list(range(count))
    commands, deltas = np.zeros((batch.size, 3)), np.zeros((batch.size, 3))
    for tick in range(int(round(duration_s / batch.control_dt))):
        t = batch.time_s
        for i in running:
            commands[i], deltas[i] = loops[i].command(t, states[i].estimate)
        batch.step(commands, deltas)
        for i in list(running):
            states[i] = batch.state(i)
            if loops[i].observe(tick, states[i], batch.simulations[i]):
                fell[i] = True
                running.remove(i)
        if not running:
            break
    return [(loop.record, fallen) for loop, fallen in zip(loops, fell)]
