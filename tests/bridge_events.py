"""Event scripts for the C++ bridge and the Python robot loop: the input of tests/test_bridge.py's comparison.

An event script is the text format of ``bridge/tools/replay_format.hpp``: ``tick`` lines (robot
clock, controller status, overrun, operator u and the estimator fields of one control tick),
``tape`` lines (command_tape_t bytes, bad ones included) and ``operator`` lines
(velocity_command_t bytes). ``bridge_player.play_in_python`` plays one through the Python robot loop;
``tests/test_bridge_events.py`` checks that the scripts reach every outcome they are meant to reach.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np

from lcm_types.cheetah_lcm import command_tape_t, velocity_command_t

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
