"""Do-no-harm guard: fades the DMDc-MPC tape to zero when the adaptation is hurting the robot.

The guard sees only what the adapter sees (the MPC's proposed tape, the error, the estimated
attitude and the leg-odometry velocity history) and never ground truth. Each adapter tick it
checks four signs of harm over a short window:

- CHATTER: a component of the proposed du_0 near its box bound reverses sign repeatedly within
  the window (the MPC answering a measurement it cannot trust with bang-bang tapes; after a kick
  on good ground the tape answers with one sign and decays);
- ERROR_GROWTH: the error energy grows while |du| is large (the tape is not reducing the error);
- ATTITUDE: roll or pitch (from the IMU orientation filter, not leg odometry) GROWING away from
  its own slow baseline while du acts, or beyond a hard limit at any time. A load's steady roll
  is the baseline, and a start-up tilt that decays is not growth, so neither trips;
- SLIP: the leg-odometry velocity changes faster than a trotting body can accelerate for a
  sustained time (median over a window, so a single kick does not count), i.e. feet slipping.

On any of them the gain on the tape ramps to zero over `fade_out_s`; the guard re-engages after
every sign has been clear for `hold_s` (after an ATTITUDE trip, with the attitude also back within
`attitude_clear_rad` of its baseline), ramping the gain back up over `fade_in_s`. A sway the robot
has without adaptation (a periodic roll under a swaying gravity) is no sign and never holds the
guard off by itself. A slip trip
also holds the guard off for a slip hold that starts at `slip_hold_s` and doubles with each
further slip trip within `slip_memory_s` (up to `slip_hold_max_s`): one slip costs seconds, ground
that keeps slipping keeps the framework off, where its error cannot be trusted. While feet slip the
tape is cut at once (`slip_fade_out_s`), not faded.
It starts disengaged (SETTLING): signs seen before the first engagement (the stand-up and first
strides) delay it until they clear but never count towards the slip hold, so a start-up
transient cannot latch the guard. While disengaged, learning is frozen. The MPC keeps solving in
the shadow, so chattering is still seen.
"""

from __future__ import annotations

import collections
import enum
from dataclasses import dataclass

import numpy as np

from adapter.guard_measures import GuardMeasures, attitude_growth, slip_acceleration, window_measures


class GuardReason(enum.IntFlag):
    """Why the guard is disengaged (several may hold at once)."""

    NONE = 0
    SETTLING = 1  # start of a run: not yet clear for hold_s
    CHATTER = 2
    ERROR_GROWTH = 4
    ATTITUDE = 8
    SLIP = 16


@dataclass(frozen=True)
class HarmGuardConfig:
    """Thresholds, windows and ramps of the do-no-harm guard."""

    enabled: bool = True  # False: gain 1 always, nothing frozen
    window_s: float = 0.4  # s, window of the tape and error checks
    large_offset_level: float = 0.5  # |du| / bound above which du counts as acting hard
    max_reversals: int = 2  # sign reversals of a hard-acting du_0 component within the window that trip
    error_growth_ratio: float = 3.0  # newest half-window error energy over oldest half
    min_error_energy: float = 0.05  # (m/s)^2, newest half-window mean |e|^2 below which growth is ignored
    # Attitude: a hard limit that trips at any time, and growth away from a slow baseline while du acts.
    # Before issue 16 any |roll|, |pitch| > 0.21 rad (12 deg) tripped; a loaded robot leaving its stand-up
    # rolled 14 deg and latched the guard. 20 deg is where the base controller itself is far from its trot.
    # These levels were set by reasoning and checked on the recorded loaded start-up
    # (tests/data/guard_load_startup.npz, not a suite case); no suite result was used to choose them.
    max_attitude_rad: float = 0.35  # |roll| or |pitch| beyond this trips at any time (20 deg)
    gait_cycle_s: float = 0.26  # s, one trot cycle: the attitude is averaged over it (the trot's rocking)
    attitude_baseline_s: float = 2.0  # s, time constant of the attitude's baseline (a load's steady tilt)
    attitude_growth_rad: float = 0.1  # |att| above |baseline| by this while du acts trips (5.7 deg)
    attitude_clear_rad: float = 0.05  # after an ATTITUDE trip, |att| above |baseline| by less counts as clear (2.9 deg)
    acting_level: float = 0.25  # |du| / bound above which du counts as acting, for attitude growth
    slip_window_s: float = 0.2  # s, window of the leg-odometry acceleration median
    max_slip_acceleration: float = 5.0  # m/s^2, median |dv/dt| of horizontal leg odometry
    hold_s: float = 1.0  # s, every sign clear for this long before (re-)engaging
    # Slip after the start-up: on good ground (friction 0.5) the Figure 6 kicks do not trip it; on friction 0.3
    # they do, about 0.3 s after each kick. With a 2 s hold the tape answering each kick raised the post-kick
    # error 13-26 % over passthrough; a first hold of 8 s spans the next kick 5 s later (4-20 %, all of it the
    # first kick). Chosen on the friction sweep's forward-trot friction-0.3 cell, seeds 0-2; judged on the
    # suite's validation cases.
    slip_hold_s: float = 8.0  # s, no slip for this long after a first slip trip before re-engaging
    slip_hold_max_s: float = 30.0  # s, the slip hold doubles with each slip trip up to this
    slip_memory_s: float = 30.0  # s, a slip trip within this of the last one doubles the hold
    # A slip in the start-up cannot tell slippery ground from a load's first strides (both slide); 0 lets it
    # only delay the first engagement. A robot expected on slippery ground may set 30 s, the guard before
    # issue 16: on friction 0.3 it kept the framework off (equal to passthrough), and off under such loads.
    startup_slip_hold_s: float = 0.0  # s, hold after a start-up slip before the first engagement
    fade_out_s: float = 0.2  # s, gain 1 -> 0
    # While feet slip the tape is cut in one adapter tick; a 0.2 s fade measured the same on the friction-0.3
    # forward cell (first-kick error 0.211/0.214 against 0.213 m/s, seeds 1 and 2).
    slip_fade_out_s: float = 0.02  # s, gain 1 -> 0 while feet slip
    fade_in_s: float = 0.5  # s, gain 0 -> 1
    # The compiled guard (adapter.harm_guard_fast) when the policy is compiled; False: this numpy guard, its oracle
    compiled: bool = True

    def __post_init__(self) -> None:
        for name in ("window_s", "slip_window_s", "fade_out_s", "slip_fade_out_s", "fade_in_s", "attitude_baseline_s",
                     "gait_cycle_s"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("hold_s", "slip_hold_s", "slip_memory_s", "startup_slip_hold_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must not be negative, got {getattr(self, name)}")
        if self.slip_hold_max_s < self.slip_hold_s:
            raise ValueError(f"slip_hold_max_s {self.slip_hold_max_s} s must not be below slip_hold_s {self.slip_hold_s} s")


@dataclass(frozen=True)
class GuardDecision:
    """The guard's answer for one tick."""

    gains: np.ndarray  # (H,) gain on each tape step, in [0, 1]
    engaged: bool  # True: learning may run
    reasons: GuardReason  # signs seen now, or SETTLING while waiting out the hold
    text: str  # human-readable reason, empty when engaged and clear


def signs_of_harm(config: HarmGuardConfig, measures: GuardMeasures) -> GuardReason:
    """The signs of harm that ``measures`` show."""
    m, reasons = measures, GuardReason.NONE
    if m.reversals >= config.max_reversals:
        reasons |= GuardReason.CHATTER
    if (m.acting_older >= config.large_offset_level and m.error_newer >= config.min_error_energy
            and m.error_newer > config.error_growth_ratio * m.error_older):
        reasons |= GuardReason.ERROR_GROWTH
    acting = m.offset_level >= config.acting_level
    if m.attitude > config.max_attitude_rad or (acting and m.attitude_growth > config.attitude_growth_rad):
        reasons |= GuardReason.ATTITUDE
    if m.slip_acceleration > config.max_slip_acceleration:
        reasons |= GuardReason.SLIP
    return reasons


class HarmGuard:
    """Gain on the MPC tape from signs of harm, with a fade and a hold before re-engaging.

    The numpy guard, kept as the oracle of ``adapter.harm_guard_fast.FastHarmGuard`` (``harm_guard:
    {compiled: false}`` in a policy config runs it).
    """

    def __init__(self, config: HarmGuardConfig, bounds: np.ndarray, step_s: float):
        self.config = config
        self.bounds = np.asarray(bounds, dtype=float)
        self.step_s = step_s
        self.window_ticks = max(2, int(round(config.window_s / step_s)))
        self.cycle_ticks = max(1, int(round(config.gait_cycle_s / step_s)))
        self.reset()

    def reset(self) -> None:
        """Start of a run: disengaged, settling."""
        self.offsets: collections.deque = collections.deque(maxlen=self.window_ticks)
        self.energies: collections.deque = collections.deque(maxlen=self.window_ticks)
        self.gain = 0.0 if self.config.enabled else 1.0
        self.engaged = not self.config.enabled
        self.ever_engaged = False  # signs before the first engagement are the start-up's
        self.clear_since_s: float | None = None
        self.last_slip_s: float | None = None
        self.slip_hold_now_s = 0.0  # s, the slip hold in force (0 until a slip trip after start-up)
        self.baseline: np.ndarray | None = None  # slow |roll|, |pitch| baseline, rad
        self.attitudes: collections.deque = collections.deque(maxlen=self.cycle_ticks)
        self.latched = GuardReason.NONE  # signs of the last trip, reported until re-engaged
        self.measures: GuardMeasures | None = None  # the last tick's

    def update(self, time_s: float, tape: np.ndarray, error: np.ndarray, rpy: np.ndarray,
               velocity_history: np.ndarray, time_history: np.ndarray | None = None) -> GuardDecision:
        """Check the signs of harm on this tick and return the gains for the proposed ``tape``.

        ``time_history`` (s) gives the robot time of each velocity sample; without it the samples
        are taken as ROBOT_RATE_HZ apart (lost states make the real gaps longer).
        """
        if not self.config.enabled:
            return GuardDecision(np.ones(len(tape)), True, GuardReason.NONE, "")
        offset = np.asarray(tape[0], dtype=float) / self.bounds
        self.offsets.append(offset)
        self.energies.append(float(np.dot(error, error)))
        growth = self._attitude_growth(np.abs(np.asarray(rpy[:2], dtype=float)))
        self.measures = self._measure(rpy, growth, offset, velocity_history, time_history)
        reasons = signs_of_harm(self.config, self.measures)
        if reasons or (growth > self.config.attitude_clear_rad and GuardReason.ATTITUDE in self.latched):
            self.clear_since_s = None
        elif self.clear_since_s is None:
            self.clear_since_s = time_s
        if GuardReason.SLIP in reasons:
            self._note_slip(time_s)
        if reasons:
            self.engaged, self.latched = False, reasons
        elif not self.engaged and self._held(time_s):
            self.engaged, self.ever_engaged, self.latched = True, True, GuardReason.NONE
        reported = GuardReason.NONE if self.engaged else reasons or self.latched | GuardReason.SETTLING
        return self._ramp(len(tape), reported)

    def apply(self, decision: GuardDecision, tape: np.ndarray) -> tuple[np.ndarray, bool]:
        """``tape`` (H, m) with each step scaled by the decision's gain, and whether any of it is non-zero."""
        scaled = tape * decision.gains[:, None]
        return scaled, bool(scaled.any())

    def _note_slip(self, time_s: float) -> None:
        """A slip sign now: after start-up, start or double the slip hold (a sign held over ticks counts once)."""
        config, previous = self.config, self.last_slip_s
        self.last_slip_s = time_s
        if not self.ever_engaged:  # the start-up: a load's first strides slide too (docs/guard.md)
            self.slip_hold_now_s = max(self.slip_hold_now_s, config.startup_slip_hold_s)
            return
        if previous is not None and time_s - previous <= 1.5 * self.step_s:
            return  # the same slip continuing
        recent = previous is not None and time_s - previous <= config.slip_memory_s and self.slip_hold_now_s > 0.0
        self.slip_hold_now_s = min(2.0 * self.slip_hold_now_s, config.slip_hold_max_s) if recent else config.slip_hold_s

    def _held(self, time_s: float) -> bool:
        """Every sign clear for hold_s, and no slip for the slip hold in force."""
        if self.clear_since_s is None or time_s - self.clear_since_s < self.config.hold_s:
            return False
        return self.last_slip_s is None or time_s - self.last_slip_s >= self.slip_hold_now_s

    def _attitude_growth(self, attitude: np.ndarray) -> float:
        """How far |roll| or |pitch|, averaged over one gait cycle, stands above its baseline (rad)."""
        self.attitudes.append(attitude)
        growth, self.baseline = attitude_growth(self.attitudes, self.baseline,
                                                min(1.0, self.step_s / self.config.attitude_baseline_s))
        return growth

    def _measure(self, rpy: np.ndarray, growth: float, offset: np.ndarray, velocity_history: np.ndarray,
                 time_history: np.ndarray | None) -> GuardMeasures:
        """Each sign's measure on this tick (the windows hold this tick's offset and error already)."""
        windows = window_measures(np.array(self.offsets), np.array(self.energies), self.window_ticks,
                                  self.config.large_offset_level)
        return GuardMeasures(*windows, float(np.max(np.abs(offset))), growth, float(np.max(np.abs(rpy[:2]))),
                             self.slip_acceleration(velocity_history, time_history))

    def slip_acceleration(self, velocity_history: np.ndarray, time_history: np.ndarray | None = None) -> float:
        """Median |dv/dt| of the horizontal leg-odometry velocity over the slip window, m/s^2 (``slip_acceleration``)."""
        return slip_acceleration(velocity_history, time_history, self.config.slip_window_s)

    def _ramp(self, horizon: int, reasons: GuardReason) -> GuardDecision:
        """Move the gain one tick along its ramp; gains over the tape continue the ramp."""
        if self.engaged:
            rate = self.step_s / self.config.fade_in_s
        elif GuardReason.SLIP in reasons and GuardReason.SETTLING not in reasons:
            rate = -self.step_s / self.config.slip_fade_out_s
        else:
            rate = -self.step_s / self.config.fade_out_s
        self.gain = float(np.clip(self.gain + rate, 0.0, 1.0))
        gains = np.clip(self.gain + rate * np.arange(horizon), 0.0, 1.0)
        return GuardDecision(gains, self.engaged, reasons, describe(reasons))


def describe(reasons: GuardReason) -> str:
    """A human-readable reason, e.g. 'harm guard: chatter, slip'."""
    names = [reason.name.lower().replace("_", " ") for reason in GuardReason if reason and reason in reasons]
    return "harm guard: " + ", ".join(names) if names else ""
