"""The numpy measures of the harm guard's signs (adapter.harm_guard), as functions of its windows.

The numpy guard calls them on its deques; the fast guard (adapter.harm_guard_fast) on ordered copies of
its rings until its compiled twin (adapter.guard_kernel) is loaded. They are the oracle of that twin.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from common.timing import ROBOT_RATE_HZ  # rate of the velocity history, Hz

NOT_FULL = float("nan")  # an error-growth measure before its window has filled


class GuardMeasures(NamedTuple):
    """What each sign of harm measured on one tick (``signs_of_harm`` compares them with the levels)."""

    reversals: int  # most sign reversals of a hard-acting du_0 component (|du| / bound) over the window
    error_older: float  # (m/s)^2, mean |e|^2 over the oldest half-window (NOT_FULL until the window fills)
    error_newer: float  # (m/s)^2, the same over the newest half-window
    acting_older: float  # mean over the oldest half-window of max |du_0| / bound
    offset_level: float  # max |du_0| / bound now
    attitude_growth: float  # rad, gait-cycle mean |roll|, |pitch| above its baseline (largest)
    attitude: float  # rad, max(|roll|, |pitch|) now
    slip_acceleration: float  # m/s^2, median |dv/dt| of the horizontal leg odometry over the slip window



def window_measures(offsets: np.ndarray, energies: np.ndarray, window_ticks: int,
                    large_level: float) -> tuple[int, float, float, float]:
    """Reversals, oldest and newest half-window mean |e|^2 and the oldest's mean max |du_0| / bound (GuardMeasures).

    ``offsets`` (n, m) and ``energies`` (n,) are the window oldest first; the error means wait for a full window.
    """
    reversals = max(sign_flips(column, large_level) for column in offsets.T)
    if len(energies) < window_ticks:
        return reversals, NOT_FULL, NOT_FULL, NOT_FULL
    half = window_ticks // 2
    acting = np.max(np.abs(offsets), axis=1)[:half].mean()
    return reversals, float(energies[:half].mean()), float(energies[half:].mean()), float(acting)


def attitude_growth(attitudes, baseline: np.ndarray | None, rate: float) -> tuple[float, np.ndarray]:
    """How far the gait-cycle mean of |roll|, |pitch| (``attitudes``, oldest first) stands above ``baseline``; the new baseline.

    The gait-cycle mean removes the trot's own rocking. The baseline follows that mean down at
    once and up at ``rate`` (step / attitude_baseline_s): a start-up tilt that decays leaves no growth
    behind, a load's steady tilt becomes the baseline, and a roll that builds up within a second stands out.
    """
    mean = np.mean(attitudes, axis=0)
    if baseline is None:
        baseline = mean.copy()
    growth = float(np.max(mean - baseline))
    rising = rate * (mean - baseline)
    return growth, np.minimum(mean, baseline + rising)


def slip_acceleration(velocity_history: np.ndarray, time_history: np.ndarray | None, slip_window_s: float) -> float:
    """Median |dv/dt| of the horizontal leg-odometry velocity over the last ``slip_window_s``, m/s^2.

    Each difference is divided by its own time step when ``time_history`` is given, so a
    state lost on the link does not double a step's apparent acceleration.
    """
    velocity = np.asarray(velocity_history, dtype=float)
    if time_history is None:
        times = np.arange(len(velocity)) / ROBOT_RATE_HZ
    else:
        times = np.asarray(time_history, dtype=float)
    recent = times >= times[-1] - slip_window_s - 0.5 / ROBOT_RATE_HZ if len(times) else times
    horizontal, times = velocity[recent, 1:3], times[recent]
    steps = np.diff(times)
    moving = steps > 0.0
    if not moving.any():
        return 0.0
    rates = np.linalg.norm(np.diff(horizontal, axis=0), axis=1)[moving] / steps[moving]
    return float(np.median(rates))


def sign_flips(values: np.ndarray, active_level: float) -> int:
    """Sign changes between successive entries whose magnitude exceeds ``active_level``."""
    signs = np.sign(values[np.abs(values) > active_level])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))
