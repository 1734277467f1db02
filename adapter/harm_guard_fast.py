"""The harm guard on ring-buffer windows and one compiled call a tick: the numpy guard's decisions, faster.

`FastHarmGuard` decides as `adapter.harm_guard.HarmGuard` (its oracle, kept: ``harm_guard: {compiled:
false}``) and keeps its holds (``_note_slip``, ``_held``). What differs is how a tick is computed: the
windows are preallocated rings, every sign's measure comes from `adapter.guard_kernel.guard_measures` in
one call, reasons are plain ints until the decision is made, and the reason texts are built once.
Until the kernels are loaded (``use_kernel``; the adapter process loads them in the background) the
measures come from the oracle's numpy functions (`adapter.guard_measures`) on ordered copies of the
rings, so the kernel can take over between any two ticks. `tests/test_harm_guard_fast.py` holds every
measure, gain, reason and state to the oracle's.
"""

from __future__ import annotations

import numpy as np

from adapter.guard_measures import GuardMeasures, attitude_growth, slip_acceleration, window_measures
from adapter.harm_guard import GuardDecision, GuardReason, HarmGuard, HarmGuardConfig, describe
from common.timing import ROBOT_RATE_HZ  # rate of the velocity history, Hz

COUNTERS = 5  # adapter.guard_kernel's counters: kept, next row, attitudes kept, their next row, baseline set
KEPT, NEXT, ATTITUDES_KEPT, ATTITUDES_NEXT, HAS_BASELINE = range(COUNTERS)
SETTLING, SLIP = int(GuardReason.SETTLING), int(GuardReason.SLIP)
CHATTER, ERROR_GROWTH, ATTITUDE = int(GuardReason.CHATTER), int(GuardReason.ERROR_GROWTH), int(GuardReason.ATTITUDE)
ALL_REASONS = sum(int(reason) for reason in GuardReason)
REASONS = tuple(GuardReason(bits) for bits in range(ALL_REASONS + 1))  # bits -> GuardReason, built once
TEXTS = tuple(describe(reason) for reason in REASONS)


class FastHarmGuard(HarmGuard):
    """The do-no-harm guard with its windows in rings and its measures compiled (module docstring)."""

    def __init__(self, config: HarmGuardConfig, bounds: np.ndarray, step_s: float, kernel=None):
        self.kernel = kernel  # adapter.guard_kernel, or None: the numpy measures
        self._out = np.empty(len(GuardMeasures._fields))
        self._large_level, self._slip_window_s = float(config.large_offset_level), float(config.slip_window_s)  # one type
        self._baseline_rate = min(1.0, step_s / config.attitude_baseline_s)
        self._fade_in_rate = step_s / config.fade_in_s
        self._slip_fade_rate = -step_s / config.slip_fade_out_s
        self._fade_out_rate = -step_s / config.fade_out_s
        super().__init__(config, bounds, step_s)

    def use_kernel(self, guard_kernel) -> None:
        """Measure by the compiled kernel (the module ``adapter.guard_kernel``) from the next tick on."""
        self.kernel = guard_kernel

    def reset(self) -> None:
        """Start of a run: disengaged, settling, windows empty."""
        self.gain = 0.0 if self.config.enabled else 1.0
        self.engaged = not self.config.enabled
        self.ever_engaged = False
        self.clear_since_s: float | None = None
        self.last_slip_s: float | None = None
        self.slip_hold_now_s = 0.0
        self.latched = 0  # GuardReason bits of the last trip
        self.measures: GuardMeasures | None = None
        self.offset_ring = np.zeros((self.window_ticks, len(self.bounds)))  # du_0 / bound, by tick
        self.energy_ring = np.zeros(self.window_ticks)  # |e|^2, by tick
        self.attitude_ring = np.zeros((self.cycle_ticks, 2))  # |roll|, |pitch|, by tick
        self.baseline_values = np.zeros(2)  # the attitude baseline, rad (valid once counters[HAS_BASELINE])
        self.counters = np.zeros(COUNTERS, dtype=np.int64)
        self._applied: tuple | None = None  # (tape, gains, scaled tape, any non-zero) of the last update

    @property
    def baseline(self) -> np.ndarray | None:
        """The slow |roll|, |pitch| baseline, rad (None before the first tick)."""
        return self.baseline_values.copy() if self.counters[HAS_BASELINE] else None

    def update(self, time_s: float, tape: np.ndarray, error: np.ndarray, rpy: np.ndarray,
               velocity_history: np.ndarray, time_history: np.ndarray | None = None) -> GuardDecision:
        """Check the signs of harm on this tick and return the gains for the proposed ``tape`` (HarmGuard.update)."""
        config = self.config
        if not config.enabled:
            return GuardDecision(np.ones(len(tape)), True, GuardReason.NONE, "")
        tape = np.ascontiguousarray(tape, dtype=np.float64)  # the policy's tape as it is (apply then knows it)
        m = self.measures = self._measure_tick(tape, error, rpy, velocity_history, time_history)
        reasons = self._signs(m)
        if reasons or (m.attitude_growth > config.attitude_clear_rad and self.latched & ATTITUDE):
            self.clear_since_s = None
        elif self.clear_since_s is None:
            self.clear_since_s = time_s
        if reasons & SLIP:
            self._note_slip(time_s)
        if reasons:
            self.engaged, self.latched = False, reasons
        elif not self.engaged and self._held(time_s):
            self.engaged, self.ever_engaged, self.latched = True, True, 0
        reported = 0 if self.engaged else reasons or self.latched | SETTLING
        return self._ramp_bits(tape, reported)

    def _signs(self, m: GuardMeasures) -> int:
        """GuardReason bits of the signs that ``m`` shows (adapter.harm_guard.signs_of_harm)."""
        config, reasons = self.config, 0
        if m.reversals >= config.max_reversals:
            reasons |= CHATTER
        if (m.acting_older >= config.large_offset_level and m.error_newer >= config.min_error_energy
                and m.error_newer > config.error_growth_ratio * m.error_older):
            reasons |= ERROR_GROWTH
        if m.attitude > config.max_attitude_rad or (m.offset_level >= config.acting_level
                                                    and m.attitude_growth > config.attitude_growth_rad):
            reasons |= ATTITUDE
        if m.slip_acceleration > config.max_slip_acceleration:
            reasons |= SLIP
        return reasons

    def _measure_tick(self, tape, error, rpy, velocity_history, time_history) -> GuardMeasures:
        """Append this tick to the rings and measure every sign (compiled, or the numpy functions)."""
        energy = float(np.dot(error, error))
        row = np.ascontiguousarray(tape[0], dtype=np.float64)
        velocity = np.ascontiguousarray(velocity_history, dtype=np.float64)
        times = self._times(velocity, time_history)
        if self.kernel is None:
            return self._numpy_measures(row, energy, np.asarray(rpy, dtype=float), velocity, times)
        out = self._out
        self.kernel.guard_measures(row, self.bounds, energy, np.ascontiguousarray(rpy, dtype=np.float64), velocity,
                                   times, self.offset_ring, self.energy_ring, self.attitude_ring, self.baseline_values,
                                   self.counters, self._large_level, self._baseline_rate, self._slip_window_s, out)
        reversals, *rest = out.tolist()
        return GuardMeasures(int(reversals), *rest)

    @staticmethod
    def _times(velocity: np.ndarray, time_history: np.ndarray | None) -> np.ndarray:
        """The samples' times, s (taken ROBOT_RATE_HZ apart without a time history, as HarmGuard does)."""
        if time_history is None:
            return np.arange(len(velocity)) / ROBOT_RATE_HZ
        return np.ascontiguousarray(time_history, dtype=np.float64)

    def _numpy_measures(self, row, energy, rpy, velocity, times) -> GuardMeasures:
        """The measures by the oracle's numpy functions on the rings in time order (before the kernel)."""
        counters, window = self.counters, self.window_ticks
        self.offset_ring[counters[NEXT]] = row / self.bounds
        self.energy_ring[counters[NEXT]] = energy
        counters[NEXT], counters[KEPT] = (counters[NEXT] + 1) % window, min(counters[KEPT] + 1, window)
        order = (np.arange(counters[KEPT]) + counters[NEXT] - counters[KEPT]) % window
        offsets = self.offset_ring[order]
        windows = window_measures(offsets, self.energy_ring[order], window, self.config.large_offset_level)
        cycle = self.cycle_ticks
        self.attitude_ring[counters[ATTITUDES_NEXT]] = np.abs(rpy[:2])
        counters[ATTITUDES_NEXT] = (counters[ATTITUDES_NEXT] + 1) % cycle
        counters[ATTITUDES_KEPT] = min(counters[ATTITUDES_KEPT] + 1, cycle)
        order = (np.arange(counters[ATTITUDES_KEPT]) + counters[ATTITUDES_NEXT] - counters[ATTITUDES_KEPT]) % cycle
        growth, baseline = attitude_growth(self.attitude_ring[order], self.baseline, self._baseline_rate)
        self.baseline_values[:], counters[HAS_BASELINE] = baseline, 1
        return GuardMeasures(*windows, float(np.max(np.abs(offsets[-1]))), growth, float(np.max(np.abs(rpy[:2]))),
                             slip_acceleration(velocity, times, self.config.slip_window_s))

    def slip_acceleration(self, velocity_history: np.ndarray, time_history: np.ndarray | None = None) -> float:
        """Median |dv/dt| of the horizontal leg-odometry velocity over the slip window, m/s^2 (HarmGuard's)."""
        velocity = np.ascontiguousarray(velocity_history, dtype=np.float64)
        times = self._times(velocity, time_history)
        if self.kernel is None:
            return slip_acceleration(velocity, times, self.config.slip_window_s)
        return self.kernel.slip_acceleration(velocity, times, self._slip_window_s)

    def apply(self, decision: GuardDecision, tape: np.ndarray) -> tuple[np.ndarray, bool]:
        """``tape`` (H, m) with each step scaled by the decision's gain, and whether any of it is non-zero.

        For the tape and decision of the last ``update`` the answer is the one its kernel call made with the gains.
        """
        applied = self._applied
        if applied is not None and applied[0] is tape and applied[1] is decision.gains:
            return applied[2], applied[3]
        if self.kernel is None:
            return super().apply(decision, tape)
        return self.kernel.scale_tape(np.ascontiguousarray(tape, dtype=np.float64), decision.gains)

    def _ramp_bits(self, tape: np.ndarray, reported: int) -> GuardDecision:
        """Move the gain one tick along its ramp; gains over the tape continue the ramp (HarmGuard._ramp).

        With the kernel the tape scaled by the gains comes from the same call, for ``apply``.
        """
        horizon = len(tape)
        if self.engaged:
            rate = self._fade_in_rate
        elif reported & SLIP and not reported & SETTLING:
            rate = self._slip_fade_rate
        else:
            rate = self._fade_out_rate
        self.gain = min(max(self.gain + rate, 0.0), 1.0)
        if self.kernel is None or tape.ndim != 2:
            self._applied = None
            gains = np.clip(self.gain + rate * np.arange(horizon), 0.0, 1.0)
        else:
            gains, scaled, nonzero = self.kernel.ramp_and_scale(self.gain, rate, tape)
            self._applied = (tape, gains, scaled, nonzero)  # what apply answers for this tape and these gains
        return GuardDecision(gains, self.engaged, REASONS[reported], TEXTS[reported])


def build_harm_guard(config: HarmGuardConfig, bounds: np.ndarray, step_s: float, compiled: bool) -> HarmGuard:
    """The fast guard when ``compiled`` and the guard's config allow it, else the numpy guard (its oracle)."""
    if compiled and config.compiled:
        return FastHarmGuard(config, bounds, step_s)
    return HarmGuard(config, bounds, step_s)
