"""Event scripts for the C++ bridge and the Python robot loop that plays them: the oracle of tests/test_bridge.py.

An event script is the text format of ``bridge/tools/replay_format.hpp``: ``tick`` lines (robot
clock, controller status, overrun, operator u and the estimator fields of one control tick),
``tape`` lines (command_tape_t bytes, bad ones included) and ``operator`` lines
(velocity_command_t bytes). ``play_in_python`` runs a script through the robot process's own
``RobotLoop`` (its ``_tick`` and its ``RobotLink`` receive path over ``memq://``) with a stand-in
simulation that returns the scripted estimates, and prints what the C++ ``mux_replay`` prints.
The tests in this file check that the scripts reach every outcome they are meant to reach.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct

import numpy as np

from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t, velocity_command_t
from robot_sim.command_mux import TapeOutcome
from robot_sim.estimator import StateEstimate
from robot_sim.lcm_bridge import ClockMode, RobotLink
from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
from robot_sim.scenario import ScenarioConfig
from robot_sim.simulation import RobotState, RobotStatus

CONTROL_DT_US = 2000  # the robot loop's clock: tick k runs at k * 2 ms
TICKS_PER_ANSWER = 10
CONTROLLER_OK, CONTROLLER_STANDING_UP, CONTROLLER_FALLEN = 0, 1, 2
KEEPALIVE_TICKS = 10  # a live operator sends every 20 ms, as the timeline and teleop do
TAPE_HEADER_BYTES = 53  # fingerprint, 4 int64, step_s, policy, num_steps
NUM_STEPS_OFFSET = 49


@dataclasses.dataclass
class Tick:
    """The inputs of one control tick."""

    utime: int
    status: int
    overrun: int
    command: tuple[float, float, float]
    estimate: dict[str, list[float]]
    contact_phase: list[float]
    stance_progress: list[float]

    def line(self) -> str:
        numbers = [*self.command, *(v for name in ESTIMATE_FIELDS for v in self.estimate[name]),
                   *self.contact_phase, *self.stance_progress]
        return " ".join(["tick", str(self.utime), str(self.status), str(self.overrun), "0",
                         *(repr(float(value)) for value in numbers)])


ESTIMATE_FIELDS = ("p", "vWorld", "vBody", "rpy", "omegaBody", "omegaWorld", "quat")


def tape_bytes(sequence: int, answers_tick: int, steps, step_s: float = 0.02, policy: int = 1) -> bytes:
    """command_tape_t bytes answering the state of tick ``answers_tick``."""
    message = command_tape_t()
    message.utime, message.sequence = 123, sequence
    message.answers_sequence, message.answers_utime = answers_tick, answers_tick * CONTROL_DT_US
    message.step_s, message.policy = step_s, policy
    message.delta_u = [[float(v) for v in row] for row in steps]
    message.num_steps = len(message.delta_u)
    return message.encode()


def with_num_steps(data: bytes, num_steps: int, keep_bytes: int | None = None) -> bytes:
    """``data`` with its num_steps field overwritten (and cut to ``keep_bytes``)."""
    patched = data[:NUM_STEPS_OFFSET] + struct.pack(">i", num_steps) + data[NUM_STEPS_OFFSET + 4:]
    return patched if keep_bytes is None else patched[:keep_bytes]


def operator_bytes(command, flags: int = 0, utime: int = 0, sequence: int = 0) -> bytes:
    """velocity_command_t bytes."""
    message = velocity_command_t()
    message.utime, message.sequence, message.command, message.flags = utime, sequence, list(command), flags
    return message.encode()


class EventScript:
    """Builds an event script tick by tick, keeping the operator command on the wire and in the ticks equal.

    Once the operator has spoken it sends its command again every KEEPALIVE_TICKS ticks, as a live
    operator does, unless the script is ``silent`` (the operator watchdog's case)."""

    def __init__(self, seed: int = 0):
        self.lines: list[str] = []
        self.tick = 0
        self.command = (0.0, 0.0, 0.0)
        self.flags = 0
        self.rng = np.random.default_rng(seed)
        self._operator_sequence = 0
        self._live = False

    def operator(self, command, flags: int = 0) -> None:
        """The operator sends a command (and switches)."""
        self._operator_sequence += 1
        self.raw("operator", operator_bytes(command, flags, self.tick * CONTROL_DT_US, self._operator_sequence))
        self.command, self.flags, self._live = tuple(float(v) for v in command), flags, True

    def silent(self, ticks: int, **estimate_overrides) -> None:
        """``ticks`` control ticks with no operator command at all."""
        live, self._live = self._live, False
        self.run(ticks, **estimate_overrides)
        self._live = live

    def raw(self, kind: str, data: bytes) -> None:
        """Bytes as received on the tape or operator channel."""
        self.lines.append(f"{kind} {data.hex()}")

    def tape(self, sequence: int, answers_tick: int, steps, step_s: float = 0.02) -> None:
        self.raw("tape", tape_bytes(sequence, answers_tick, steps, step_s))

    def run(self, ticks: int, status: int = CONTROLLER_OK, overrun: int = 0, **estimate_overrides) -> None:
        """``ticks`` control ticks with a plausible trotting estimate (fields overridable)."""
        for _ in range(ticks):
            if self._live and self.tick % KEEPALIVE_TICKS == 0:
                self.operator(self.command, self.flags)
            self.lines.append(self._tick(status, overrun, estimate_overrides).line())
            self.tick += 1

    def _tick(self, status: int, overrun: int, overrides: dict) -> Tick:
        t = self.tick * CONTROL_DT_US * 1e-6
        noise = self.rng.uniform(-0.01, 0.01, 24)
        yaw = 0.1 * t
        estimate = {
            "p": [0.5 * t, 0.01 * math.sin(t), 0.28 + noise[0]],
            "vWorld": [0.5 + noise[1], noise[2], noise[3]],
            "vBody": [0.5 + noise[4], noise[5], noise[6]],
            "rpy": [noise[7], noise[8], yaw],
            "omegaBody": [noise[9], noise[10], 0.1 + noise[11]],
            "omegaWorld": [noise[12], noise[13], 0.1 + noise[14]],
            "quat": [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)],
        }
        estimate.update({name: list(value) for name, value in overrides.items()})
        phase = (t / 0.26 + np.array([0.0, 0.5, 0.5, 0.0])) % 1.0
        stance = np.where((phase >= 0.25) & (phase < 0.75), (phase - 0.25) / 0.5, 0.0)
        return Tick(self.tick * CONTROL_DT_US, status, overrun, self.command, estimate, phase.tolist(),
                    stance.tolist())

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def ramp(start: float, stop: float, steps: int, axis: int = 1) -> list[list[float]]:
    """A tape whose one axis goes linearly from ``start`` to ``stop``."""
    rows = np.zeros((steps, 3))
    rows[:, axis] = np.linspace(start, stop, steps)
    return rows.tolist()


def scripted_events() -> EventScript:
    """Late, expired, duplicate, stale, future, invalid and malformed tapes, safety fallbacks, an e-stop."""
    script = EventScript(seed=1)
    script.operator([0.0, 0.5, 0.0])
    script.run(5)
    script.tape(1, 0, ramp(0.0, 0.2, 10))                # answers tick 0, arrives at tick 4
    script.run(20)
    script.tape(2, 10, ramp(0.2, 0.1, 10))               # late: answers tick 10, arrives at tick 24
    script.tape(2, 10, ramp(0.2, 0.1, 10))               # the same tape again: duplicate
    script.tape(3, 0, ramp(0.0, 0.1, 10))                # stale
    script.tape(4, 200, ramp(0.0, 0.1, 10))              # from the robot's future
    script.run(3)
    script.tape(5, 20, [[0.0, 0.0, 0.0]] * 201)          # too many steps
    script.run(2)
    for step_s in (0.0, -0.02, 1.5, 4e-7):               # bad steps
        script.tape(6, 20, ramp(0.1, 0.1, 5), step_s=step_s)
    script.tape(7, 20, ramp(0.1, 0.7, 5))                # beyond the v_x limit
    script.tape(8, 20, [[1.2, 0.0, 0.0]])                # beyond the yaw-rate limit
    script.run(4)
    script.tape(9, 30, ramp(0.1, 0.15, 4), step_s=0.015)  # accepted: clears the rejected flag
    script.tape(10, 30, ramp(0.15, 0.1, 3))              # same state, new tape: replaces
    script.run(150)                                      # both run out: expired
    good = tape_bytes(11, script.tick - 1, ramp(0.1, 0.1, 5))
    script.raw("tape", good[:3])                         # too short
    script.raw("tape", good[:-1])                        # truncated
    script.raw("tape", good + b"\x00")                   # trailing bytes
    script.raw("tape", with_num_steps(good, -1, TAPE_HEADER_BYTES))   # negative length
    script.raw("tape", with_num_steps(good, -1))         # negative length, then bytes
    script.raw("tape", with_num_steps(good, 2**31 - 1))  # huge length
    script.raw("tape", bytes([good[0] ^ 0xFF]) + good[1:])  # unknown fingerprint
    script.raw("tape", operator_bytes([0.0, 0.0, 0.0]))  # another project type
    script.raw("tape", tape_bytes(12, script.tick - 1, [[0.0, math.nan, 0.0]]))     # NaN step
    script.raw("tape", tape_bytes(12, script.tick - 1, [[0.0, 0.0, 0.0]], math.inf))  # infinite step_s
    script.raw("operator", operator_bytes([0.0, 0.5, 0.0])[:-2])  # truncated operator command
    script.raw("operator", operator_bytes([0.0, math.inf, 0.0]))  # non-finite operator command
    script.run(2)
    script.tape(13, script.tick - 1, [])                 # empty tape: accepted, expires at once
    script.run(3)
    script.tape(14, script.tick - 1, ramp(0.0, 0.3, 10))  # rises 0.033 m/s a step: within the rate limit
    script.run(12)
    script.tape(15, script.tick - 1, [[0.0, 0.3, 0.0]] * 10)  # jumps from 0.033 to 0.3: rate fallback
    script.run(3)
    script.tape(16, script.tick - 1, ramp(0.0, 0.1, 10))  # ignored in fallback
    script.run(499)
    script.run(3, overrun=1)                             # hold_s passes: fallback ends
    script.tape(17, script.tick - 1, ramp(0.0, 0.1, 50))
    script.run(5)
    script.run(3, rpy=[0.6, 0.0, 0.0])                   # roll beyond limit
    script.run(2, vWorld=[math.nan, 0.0, 0.0])           # non-finite estimate
    script.run(510)
    script.operator([0.3, 0.5, -0.2])
    script.tape(18, script.tick - 1, ramp(0.0, 0.1, 50))  # playing when the operator falls silent
    script.silent(300)                                   # 0.5 s of silence: the watchdog trips, the tape is dropped
    script.tape(19, script.tick - 1, ramp(0.0, 0.1, 20))  # ignored while the operator is silent
    script.silent(100)                                   # the ramp reaches zero on every axis
    script.silent(3, rpy=[0.6, 0.0, 0.0])                # a safety failure under the watchdog: its status wins
    script.silent(20)
    script.operator([0.0, 0.4, 0.0])                     # a fresh command: resumes, still in safety fallback
    script.run(510)
    script.tape(20, script.tick - 1, ramp(0.0, 0.1, 20))
    script.run(4, status=CONTROLLER_STANDING_UP)
    script.operator([0.2, 0.3, -0.1])
    script.run(6)
    script.operator([0.2, 0.3, -0.1], flags=velocity_command_t.FLAG_ESTOP)  # e-stop latches
    script.tape(21, script.tick - 1, ramp(0.0, 0.1, 20))  # ignored after the e-stop
    script.run(5)
    script.run(1, status=CONTROLLER_FALLEN)
    return script


def random_events(seed: int, ticks: int = 2000) -> EventScript:
    """Tapes at random moments answering recent (sometimes future or old) states, with random
    lengths, steps and values, duplicates, malformed bytes, roll spikes and operator changes."""
    script = EventScript(seed=seed)
    rng = np.random.default_rng(seed + 100)
    script.operator([0.0, 0.4, 0.0])
    sequence, last_tape, silence = 0, None, 0
    for _ in range(ticks):
        draw = rng.uniform()
        if silence == 0 and rng.uniform() < 0.002:
            silence = int(rng.integers(50, 500))  # the operator falls silent; over 250 ticks the watchdog trips
        if draw < 0.08:
            sequence += int(rng.integers(0, 2))  # sometimes the same number again
            answers = max(0, script.tick - int(rng.integers(-2, 40)))
            steps = int(rng.integers(0, 14))
            rows = np.cumsum(rng.uniform(-0.02, 0.02, (steps, 3)), axis=0)
            kind = rng.uniform()
            if steps and kind < 0.04:
                rows[-1, 1] = 0.65  # beyond the v_x limit: rejected
            elif steps and kind < 0.06:
                rows[:, 2] += 0.3  # a jump the safety checker's rate limit stops
            step_s = 0.02 if rng.uniform() < 0.8 else float(rng.choice([0.002, 0.0105, 0.05, 0.0, 2.0, 1e-6]))
            last_tape = tape_bytes(sequence, answers, rows.tolist(), step_s)
            script.raw("tape", last_tape)
        elif draw < 0.095 and last_tape is not None:
            script.raw("tape", last_tape)  # duplicate delivery
        elif draw < 0.1 and last_tape is not None:
            cut = int(rng.integers(1, len(last_tape)))
            script.raw("tape", last_tape[:cut])
        elif draw < 0.102:
            script.operator(rng.uniform(-0.3, 0.6, 3).round(3).tolist())
        spike = rng.uniform() < 0.0007
        overrides = {"rpy": [0.0, 0.7, 0.0]} if spike else {}
        if silence:
            silence -= 1
            script.silent(1, overrun=int(rng.uniform() < 0.01), **overrides)
        else:
            script.run(1, overrun=int(rng.uniform() < 0.01), **overrides)
    return script


# ---- the Python side ---------------------------------------------------------------------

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


# ---- the scripts reach what they are meant to ---------------------------------------------

def _results(lines: list[str], kind: str) -> set[str]:
    return {line.split()[1] for line in lines if line.startswith(kind + " ")}


def test_the_scripted_events_reach_every_outcome_and_bad_kind() -> None:
    lines = play_in_python(scripted_events().text())
    tape_results = _results(lines, "tape")
    # From bytes, a non-finite tape is dropped by the decoder (bad_non_finite) before the mux sees
    # it, and a decoded tape always has 3 columns: NON_FINITE and BAD_SHAPE are unit-tested instead.
    expected_outcomes = {outcome.value for outcome in TapeOutcome} - {TapeOutcome.BAD_SHAPE.value,
                                                                      TapeOutcome.NON_FINITE.value}
    assert expected_outcomes <= tape_results, expected_outcomes - tape_results
    bad_kinds = {"bad_too_short", "bad_truncated", "bad_trailing_bytes", "bad_bad_length", "bad_unknown_type",
                 "bad_wrong_type", "bad_non_finite"}
    assert bad_kinds <= tape_results, bad_kinds - tape_results
    assert {"ignored_fallback", "ignored_estop", "ignored_operator_timeout"} <= tape_results
    assert _results(lines, "operator") == {"ok", "bad_truncated", "bad_non_finite"}
    statuses = {int(line.split()[10]) for line in lines if line.startswith("tick ")}
    assert statuses == {robot_state_t.STATUS_OK, robot_state_t.STATUS_STANDING_UP, robot_state_t.STATUS_FALLEN,
                        robot_state_t.STATUS_ESTOP, robot_state_t.STATUS_SAFETY_FALLBACK,
                        robot_state_t.STATUS_OPERATOR_TIMEOUT}
    flags = 0
    for line in lines:
        if line.startswith("tick "):
            flags |= int(line.split()[11])
    assert flags == (robot_state_t.FLAG_TAPE_PLAYING | robot_state_t.FLAG_TAPE_EXPIRED
                     | robot_state_t.FLAG_TAPE_REJECTED | robot_state_t.FLAG_DEADLINE_OVERRUN)


def test_a_late_tape_plays_from_the_step_robot_time_has_reached() -> None:
    lines = [line.split() for line in play_in_python(scripted_events().text()) if line.startswith("tick ")]
    # tape 2 answers tick 10 (20 ms) and arrives after tick 24 (48 ms): tick 25 (50 ms) plays its step 1
    assert (lines[25][8], lines[25][9]) == ("2", "1")


def test_a_silent_operator_ramps_the_command_to_zero_and_a_fresh_command_resumes() -> None:
    """The scripted silence: 0.5 s of robot time after the last command the watchdog trips, the
    command [0.3, 0.5, -0.2] falls at 4 rad/s^2 and 2 m/s^2 to zero, tapes are ignored, and a roll
    spike under it shows the watchdog's status; the next command runs at once."""
    ticks = [line.split() for line in play_in_python(scripted_events().text()) if line.startswith("tick ")]
    status = [int(fields[10]) for fields in ticks]
    tripped = [index for index, value in enumerate(status) if value == robot_state_t.STATUS_OPERATOR_TIMEOUT]
    first, last = tripped[0], tripped[-1]
    assert len(tripped) == last - first + 1  # one silence, ticks in a row
    assert status[first - 1] == robot_state_t.STATUS_OK and status[last + 1] == robot_state_t.STATUS_SAFETY_FALLBACK
    before = [float(value) for value in ticks[first - 1][2:5]]
    assert before[0] == 0.3 and before[2] == -0.2 and float(ticks[first - 1][6]) > 0.0  # u + a playing tape
    command = np.array([[float(value) for value in fields[2:5]] for fields in ticks[first:last + 1]])
    assert ticks[first][8] == "-1"  # the tape is dropped on the tick that trips
    np.testing.assert_allclose(command[1], [0.3 - 4.0 * 0.002, 0.5 - 2.0 * 0.002, -0.2 + 2.0 * 0.002], atol=1e-12)
    assert np.all(np.abs(command[125:]) == 0.0)  # 0.5 m/s at 2 m/s^2: 0.25 s, 125 ticks
    assert np.all(np.diff(np.abs(command), axis=0) <= 0.0)
    assert [float(value) for value in ticks[last + 1][2:5]] == [0.0, 0.4, 0.0]


def test_the_random_events_play_tapes_and_fall_back() -> None:
    lines = play_in_python(random_events(seed=0).text())
    tape_results = [line.split()[1] for line in lines if line.startswith("tape ")]
    assert tape_results.count("accepted") > 30 and "duplicate" in tape_results and "stale" in tape_results
    assert "ignored_fallback" in tape_results and "beyond_limit" in tape_results
    assert "ignored_operator_timeout" in tape_results
    playing = sum(1 for line in lines if line.startswith("tick ") and int(line.split()[11]) & robot_state_t.FLAG_TAPE_PLAYING)
    assert playing > 300
