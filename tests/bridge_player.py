"""The Python side of the bridge comparison: an event script played through the robot process's own loop.

``play_in_python`` runs a script (``tests/bridge_events.py``) through the robot process's ``RobotLoop``
(its ``_tick`` and its ``RobotLink`` receive path over ``memq://``) with a stand-in simulation that
returns the scripted estimates, and prints what the C++ ``mux_replay`` prints: the oracle of
tests/test_bridge.py.
"""

from __future__ import annotations

import functools

import numpy as np

from bridge_events import CONTROL_DT_US, CONTROLLER_FALLEN, CONTROLLER_STANDING_UP, ESTIMATE_FIELDS, Tick
from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t
from robot_sim.estimator import StateEstimate
from robot_sim.lcm_bridge import ClockMode, RobotLink
from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
from robot_sim.scenario import ScenarioConfig
from robot_sim.simulation import RobotState, RobotStatus


class ScriptedSimulation:
    """Stands in for robot_sim.simulation.Simulation: each tick publishes the scripted estimate.

    ``prepare`` sets the tick's inputs before ``RobotLoop._tick`` runs, so the loop's safety check
    sees this tick's estimate (as on Cheetah-Software, where the estimator runs before control).
    ``step`` returns what the simulator would publish for the command it is given.
    """

    def __init__(self):
        self.scenario = ScenarioConfig()
        self.control_dt = self.scenario.control_dt_s
        self.state: RobotState | None = None
        self.fallen = False
        self.estopped = False
        self.executed: list[tuple[np.ndarray, np.ndarray]] = []

    def prepare(self, tick: Tick) -> None:
        self.fallen = tick.status == CONTROLLER_FALLEN
        self.state = self._state(tick, np.asarray(tick.command), np.asarray(tick.command), RobotStatus.OK)
        self._tick = tick

    def step(self, command: np.ndarray, delta_u: np.ndarray) -> RobotState:
        total = (np.zeros(3) + command) if self.estopped else command + delta_u
        status = RobotStatus.ESTOP if self.estopped else (
            RobotStatus.STANDING_UP if self._tick.status == CONTROLLER_STANDING_UP else RobotStatus.OK)
        self.executed.append((total, np.asarray(delta_u, dtype=float)))
        return self._state(self._tick, command, total, status)

    def estop(self) -> None:
        self.estopped = True

    @staticmethod
    def _state(tick: Tick, command: np.ndarray, total: np.ndarray, status: RobotStatus) -> RobotState:
        e = {name: np.array(value, dtype=float) for name, value in tick.estimate.items()}
        estimate = StateEstimate(e["p"], e["vWorld"], e["vBody"], e["rpy"], e["omegaBody"], e["omegaWorld"],
                                 e["quat"], np.eye(3), np.zeros(3), np.zeros((4, 3)))
        return RobotState(tick.utime * 1e-6, estimate, np.array(tick.contact_phase), np.array(tick.stance_progress),
                          np.array(command, dtype=float).copy(), total, status)


def parse_tick(fields: list[str]) -> Tick:
    """A tick line's fields after the word "tick"."""
    numbers = [float(value) for value in fields[4:]]
    estimate, offset = {}, 3
    for name in ESTIMATE_FIELDS:
        size = 4 if name == "quat" else 3
        estimate[name], offset = numbers[offset:offset + size], offset + size
    return Tick(int(fields[0]), int(fields[1]), int(fields[2]), tuple(numbers[:3]), estimate,
                numbers[offset:offset + 4], numbers[offset + 4:offset + 8])


def _number(value: float) -> str:
    return repr(float(value))


class PythonRobotSide:
    """The robot process's loop (RobotLoop) fed from an event script, printing as mux_replay does."""

    def __init__(self):
        self.sim = ScriptedSimulation()
        self.loop = RobotLoop(self.sim, functools.partial(RobotLink, "memq://"), ClockMode.REALTIME,
                              RobotLoopConfig(report_every_s=0.0), log=lambda _line: None)
        self.tick_index = 0

    def receive(self, kind: str, data: bytes) -> str:
        """Deliver bytes on a channel through the robot's RobotLink; what the loop did with them."""
        link, mux = self.loop.link, self.loop.mux
        bad_before, outcomes_before = dict(link.bad_input.counts), dict(mux.outcomes)
        channel = channels.ADAPTER_TAPE if kind == "tape" else channels.OPERATOR_COMMAND
        link.lcm.publish(channel, data)
        if link.handle(0.0) != 1:
            raise AssertionError("memq:// did not deliver the message")
        for key, count in link.bad_input.counts.items():
            if count > bad_before.get(key, 0) and not key[1].startswith("rejected"):
                return f"bad_{key[1]}"
        if kind == "operator":
            return "ok"
        for outcome, count in mux.outcomes.items():
            if count > outcomes_before.get(outcome, 0):
                return outcome.value
        if self.loop._estop:
            return "ignored_estop"
        return "ignored_operator_timeout" if self.loop.watchdog.tripped else "ignored_fallback"

    def tick(self, tick: Tick) -> str:
        """One control tick through RobotLoop._tick."""
        if tick.utime != self.tick_index * CONTROL_DT_US:
            raise ValueError(f"the robot loop's clock is tick * {CONTROL_DT_US} us; got {tick.utime}")
        self.sim.prepare(tick)
        published = self.loop._tick(self.tick_index, bool(tick.overrun))
        # the published bytes (an encoded state, or a robot_state_t to encode), decoded again
        data = published.data if hasattr(published, "data") else published.encode()
        message = robot_state_t.decode(data)
        self.tick_index += 1
        total, delta = self.sim.executed[-1]
        estop = int(self.loop._estop)
        return " ".join(["tick", str(message.sequence), *map(_number, total), *map(_number, delta),
                         str(message.tape_sequence), str(message.tape_step), str(message.status), str(message.flags),
                         str(estop), data.hex()])

    def counts(self) -> list[str]:
        mux = self.loop.mux
        lines = [f"count outcome {outcome.value} {count}" for outcome, count in mux.outcomes.items() if count]
        lines.append(f"count expirations {mux.expirations}")
        lines.append(f"count safety_failures {self.loop.safety.checker.failures}")
        lines += [f"count bad {channel} {kind} {count}"
                  for (channel, kind), count in self.loop.link.bad_input.counts.items() if count]
        return lines


def play_in_python(text: str) -> list[str]:
    """The lines mux_replay prints for this script, computed by the Python robot loop."""
    side = PythonRobotSide()
    out = []
    for line in text.splitlines():
        fields = line.split()
        if not fields:
            continue
        if fields[0] == "tick":
            out.append(side.tick(parse_tick(fields[1:])))
        else:
            out.append(f"{fields[0]} {side.receive(fields[0], bytes.fromhex(fields[1]))}")
    return out + side.counts()
