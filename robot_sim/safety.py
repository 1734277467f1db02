"""Robot-side safety checker (Cheetah-Software `SafetyChecker`): the state before control, the command after the mux.

Rules, one reason per failure:

| rule | checks | limit (`SafetyConfig`) |
|---|---|---|
| NON_FINITE_ESTIMATE | every number of the state estimate is finite | - |
| ROLL, PITCH | estimated roll, pitch (IMU orientation filter) | `max_roll_rad`, `max_pitch_rad` |
| DELTA_U_LIMIT | each axis of the offset the mux plays, du = u_tot - u | `max_delta_u` |
| DELTA_U_RATE | change of du between control ticks, away from zero | `max_delta_u_step` |

On any failure the robot is in fallback: the tape is dropped, offered tapes are ignored, the robot
runs the operator command alone and publishes `STATUS_SAFETY_FALLBACK`; it leaves fallback once no
rule has failed for `hold_s`. The operator command itself is trusted (it is what the fallback runs).
`SafeMux` puts the checker behind the `CommandMux`, so the robot process and the in-process closed
loop play tapes the same way. Pure logic: no LCM, no wall clock; time is an argument.
"""

from __future__ import annotations

import math
import enum
from dataclasses import dataclass

import numpy as np

from robot_sim.command_mux import COMMAND_SIZE, NO_TAPE, CommandMux, CommandTape, MuxOutput, TapeOutcome
from robot_sim.estimator import StateEstimate

MICROSECONDS_PER_SECOND = 1_000_000


class SafetyReason(enum.Enum):
    """Why a check failed."""

    NON_FINITE_ESTIMATE = "non-finite state estimate"
    ROLL = "roll beyond limit"
    PITCH = "pitch beyond limit"
    DELTA_U_LIMIT = "delta_u beyond per-axis limit"
    DELTA_U_RATE = "delta_u changing too fast"


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the robot-side safety checker and the e-stop damping (section ``safety`` of a scenario)."""

    enabled: bool = True  # False: no checks, never in fallback
    max_roll_rad: float = 0.5  # |roll| of the estimate, rad (Cheetah-Software checkSafeOrientation)
    max_pitch_rad: float = 0.5  # |pitch| of the estimate, rad
    max_delta_u: tuple[float, float, float] = (1.0, 0.6, 0.4)  # |du| per axis: rad/s, m/s, m/s
    # |du change| between consecutive control ticks (2 ms), moving away from zero: rad/s, m/s, m/s.
    # A tape changes du only at its step boundaries; the adapter's MPC moves at most 0.04 m/s per step.
    max_delta_u_step: tuple[float, float, float] = (0.5, 0.25, 0.25)
    hold_s: float = 1.0  # s without any failure before tapes are played again
    # E-stop: damped stand-down, leg torque = -kd qd only (Cheetah-Software's damping mode)
    estop_joint_damping_nms: float = 2.0  # N m s/rad at each joint
    # Operator watchdog (robot_sim/operator_watchdog.py), real-time robot only: no operator command for
    # this long (s, robot time) ramps the command to zero and trots in place; 0 turns it off.
    operator_timeout_s: float = 0.5
    # ... at this rate per axis: rad/s^2, m/s^2, m/s^2 (1 m/s stops in 0.5 s after the timeout)
    operator_stop_deceleration: tuple[float, float, float] = (4.0, 2.0, 2.0)

    def __post_init__(self) -> None:
        for name in ("max_roll_rad", "max_pitch_rad", "hold_s", "estop_joint_damping_nms", "operator_timeout_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must not be negative, got {getattr(self, name)}")
        for name in ("max_delta_u", "max_delta_u_step"):
            if len(getattr(self, name)) != COMMAND_SIZE or min(getattr(self, name)) < 0.0:
                raise ValueError(f"{name} must be {COMMAND_SIZE} non-negative limits, got {getattr(self, name)}")
        deceleration = self.operator_stop_deceleration
        if len(deceleration) != COMMAND_SIZE or not all(math.isfinite(rate) and rate > 0.0 for rate in deceleration):
            raise ValueError(f"operator_stop_deceleration must be {COMMAND_SIZE} positive finite rates "
                             f"[rad/s^2, m/s^2, m/s^2], got {deceleration}")


def check_state(config: SafetyConfig, estimate: StateEstimate) -> SafetyReason | None:
    """The state rules: a finite estimate, then roll and pitch limits."""
    position, velocity, rpy, omega, quat = (estimate.position, estimate.velocity_world, estimate.rpy,
                                            estimate.omega_body, estimate.quat_wxyz)
    # the sum of squares, in the order sum() over the five would take: any NaN or inf makes it not finite
    if not math.isfinite(float(position.dot(position)) + float(velocity.dot(velocity)) + float(rpy.dot(rpy))
                         + float(omega.dot(omega)) + float(quat.dot(quat))):
        return SafetyReason.NON_FINITE_ESTIMATE
    roll, pitch, _ = rpy.tolist()
    if abs(roll) > config.max_roll_rad:
        return SafetyReason.ROLL
    if abs(pitch) > config.max_pitch_rad:
        return SafetyReason.PITCH
    return None


def check_command(config: SafetyConfig, delta_u: np.ndarray, previous_delta_u: np.ndarray) -> SafetyReason | None:
    """The command rules on the offset the mux plays: per-axis limits, then the rate away from zero."""
    now, before = np.asarray(delta_u, dtype=float).tolist(), np.asarray(previous_delta_u, dtype=float).tolist()
    for value, limit in zip(now, config.max_delta_u):
        if not abs(value) <= limit:  # NaN fails too
            return SafetyReason.DELTA_U_LIMIT
    if now == before:  # the common tick (a tape step holds for 10): finite (limits passed) and unchanged
        return None
    for value, last, step in zip(now, before, config.max_delta_u_step):  # plain floats: 3 axes, 500 Hz
        towards_zero = value * last >= 0.0 and abs(value) <= abs(last)
        if abs(value - last) > step and not towards_zero:
            return SafetyReason.DELTA_U_RATE
    return None


def check_state_reference(config: SafetyConfig, estimate: StateEstimate) -> SafetyReason | None:
    """``check_state`` as first written (its test oracle)."""
    values = (estimate.position, estimate.velocity_world, estimate.rpy, estimate.omega_body, estimate.quat_wxyz)
    if not math.isfinite(sum(float(value.dot(value)) for value in values)):
        return SafetyReason.NON_FINITE_ESTIMATE
    roll, pitch, _ = estimate.rpy.tolist()
    if abs(roll) > config.max_roll_rad:
        return SafetyReason.ROLL
    if abs(pitch) > config.max_pitch_rad:
        return SafetyReason.PITCH
    return None


def check_command_reference(config: SafetyConfig, delta_u: np.ndarray,
                            previous_delta_u: np.ndarray) -> SafetyReason | None:
    """``check_command`` as first written (its test oracle)."""
    now, before = np.asarray(delta_u, dtype=float).tolist(), np.asarray(previous_delta_u, dtype=float).tolist()
    if not all(abs(value) <= limit for value, limit in zip(now, config.max_delta_u)):
        return SafetyReason.DELTA_U_LIMIT
    for value, last, step in zip(now, before, config.max_delta_u_step):
        towards_zero = value * last >= 0.0 and abs(value) <= abs(last)
        if abs(value - last) > step and not towards_zero:
            return SafetyReason.DELTA_U_RATE
    return None


class SafetyChecker:
    """The rules and the fallback state: in fallback from a failure until ``hold_s`` without one."""

    def __init__(self, config: SafetyConfig | None = None):
        self.config = config or SafetyConfig()
        self.reset()

    def reset(self) -> None:
        """Not in fallback, nothing played."""
        self.fallback = False
        self.reason: SafetyReason | None = None  # the latest failure while in fallback
        self.last_failure_s = -np.inf
        self.previous_delta_u = np.zeros(COMMAND_SIZE)
        self.failures = 0  # ticks that entered fallback

    def check(self, time_s: float, estimate: StateEstimate | None, delta_u: np.ndarray) -> np.ndarray:
        """The offset to play this tick: ``delta_u`` if every rule passes and not in fallback, else zeros."""
        if not self.config.enabled:
            return delta_u
        reason = check_state(self.config, estimate) if estimate is not None else None
        if reason is None and not self.fallback:
            reason = check_command(self.config, delta_u, self.previous_delta_u)
        if reason is not None:
            self.failures += 0 if self.fallback else 1
            self.fallback, self.reason, self.last_failure_s = True, reason, time_s
        elif self.fallback and time_s - self.last_failure_s >= self.config.hold_s:
            reason = check_command(self.config, delta_u, self.previous_delta_u)  # the tick that leaves plays du
            if reason is None:
                self.fallback, self.reason = False, None
            else:
                self.reason, self.last_failure_s = reason, time_s
        played = np.zeros(COMMAND_SIZE) if self.fallback else np.asarray(delta_u, dtype=float)
        self.previous_delta_u = played
        return played


class SafeMux:
    """The command mux followed by the safety checker: what both robot loops call each tick."""

    def __init__(self, mux: CommandMux, checker: SafetyChecker):
        self.mux, self.checker = mux, checker

    @property
    def fallback(self) -> bool:
        """Whether the robot runs the operator command alone after a failed check."""
        return self.checker.fallback

    def offer(self, tape: CommandTape, now_us: int) -> TapeOutcome | None:
        """Offer a tape to the mux; ignored (None) in fallback."""
        return None if self.checker.fallback else self.mux.offer(tape, now_us)

    def command(self, command_operator: np.ndarray, now_us: int, estimate: StateEstimate | None) -> MuxOutput:
        """The mux's command for this tick with the checker applied; in fallback the tape is dropped."""
        playback = self.mux.command(command_operator, now_us)
        delta = self.checker.check(now_us / MICROSECONDS_PER_SECOND, estimate, playback.delta_u)
        if not self.checker.fallback:
            return playback
        self.mux.reset()
        return MuxOutput(np.asarray(command_operator, dtype=float) + delta, delta, NO_TAPE, NO_TAPE, False,
                         playback.tape_expired, playback.tape_rejected)
