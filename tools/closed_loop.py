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
           "mode", "mlp_gain", "dmdc_gain", "solve_ms")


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


def run_closed_loop(sim: Simulation, policy: Policy, schedule: CommandSchedule, duration_s: float,
                    extra_delta: Callable[[float], np.ndarray] | None = None,
                    mux_config: CommandMuxConfig | None = None) -> tuple[RunRecord, bool]:
    """Run from the current (stood-up) state; return the 50 Hz record and whether the robot fell.

    ``extra_delta(t)`` adds a scripted command perturbation on top of the tape (DMDc data kicks); it
    stands for the operator's command, so it is added after the safety checker, which trusts the operator.
    In safety fallback the policy sees the robot as not OK, as the adapter process does.
    """
    mux, history = SafeMux(CommandMux(mux_config), SafetyChecker(sim.scenario.safety)), HistoryBuffer(HISTORY_STATES)
    policy.reset()
    record, tape_number = RunRecord(), 0
    for tick in range(int(round(duration_s / sim.control_dt))):
        t = sim.time_s
        command, switches = schedule(t)
        delta = mux.command(command, int(round(t * MICROSECONDS)), sim.state.estimate).delta_u
        if extra_delta is not None:
            delta = delta + extra_delta(t)
        state = sim.step(command, delta)
        est = state.estimate
        velocity = np.array([est.omega_world[2], est.velocity_body[0], est.velocity_body[1]])
        utime = int(round(state.time_s * MICROSECONDS))
        history.append(_Sample(utime, state.command_operator, state.command_total, state.contact_phase, velocity))
        if sim.fallen:
            return record, True
        if tick % ADAPTER_PERIOD_TICKS:
            continue
        observation = Observation(state.time_s, tick, state.command_operator, state.command_total,
                                  state.contact_phase, velocity, est.rpy, switches,
                                  state.status == RobotStatus.OK and not mux.fallback, history.history())
        output: PolicyOutput = policy.act(observation)
        tape_number += 1
        mux.offer(CommandTape(tape_number, tick, utime, ADAPTER_PERIOD_S, output.tape, int(output.source)),
                  int(round(sim.time_s * MICROSECONDS)))
        s = output.status
        record.rows.append((state.time_s, *command, *(state.command_total - state.command_operator), *velocity,
                            *true_velocity_components(sim), *s.velocity_steady_state, *s.error, int(s.mode),
                            s.mlp_gain_norm, s.dmdc_gain_norm, s.solve_time_ms))
    return record, False
