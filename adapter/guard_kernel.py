"""Compiled twin of the harm guard's windows (adapter.harm_guard): every sign's measure in one call a tick.

The fast guard (adapter.harm_guard_fast) keeps its windows in ring arrays. `guard_measures` appends this
tick's du_0 / bound, |e|^2 and |roll|, |pitch| and computes what the numpy guard computes, in the same
floating-point operations, so each measure is the numpy guard's to the bit:

- the means of a 1-D window by numpy's pairwise sum (`pairwise_sum`: blocks of 128, eight accumulators);
- the gait-cycle mean of the (n, 2) attitudes row by row (numpy reduces axis 0 of a row-major array so);
- NaN carried as np.max, np.minimum and np.median carry it;
- the median as the middle value, or the mean of the two middle values.

`tests/test_harm_guard_fast.py` holds every measure, gain and decision to the numpy guard's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from common.timing import ROBOT_RATE_HZ

PAIRWISE_BLOCK = 128  # numpy's pairwise-summation block (PW_BLOCKSIZE)
HALF_SAMPLE_S = 0.5 / ROBOT_RATE_HZ  # s, the slip window's margin, as the numpy guard adds it
# counters (int64): offsets and errors kept, their next row, attitudes kept, their next row, baseline set
KEPT, NEXT, ATTITUDES_KEPT, ATTITUDES_NEXT, HAS_BASELINE = range(5)
COUNTERS = 5
# out (float64): the fields of adapter.harm_guard.GuardMeasures, in order
MEASURES = 8


@njit(cache=True)
def block_sum(values, start, stop):
    """Sum of values[start:stop], at most PAIRWISE_BLOCK of them, in numpy's order (eight accumulators)."""
    count = stop - start
    if count < 8:
        total = 0.0
        for i in range(start, stop):
            total += values[i]
        return total
    r0, r1, r2, r3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    r4, r5, r6, r7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = 8
    while i < count - count % 8:
        at = start + i
        r0, r1, r2, r3 = r0 + values[at], r1 + values[at + 1], r2 + values[at + 2], r3 + values[at + 3]
        r4, r5, r6, r7 = r4 + values[at + 4], r5 + values[at + 5], r6 + values[at + 6], r7 + values[at + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for at in range(start + i, stop):
        total += values[at]
    return total


@njit(cache=True)
def pairwise_sum(values, start, stop):
    """Sum of values[start:stop] in numpy's order of additions (its pairwise_sum).

    Above PAIRWISE_BLOCK numpy halves the range (the first half a multiple of 8) and adds the halves'
    sums; this walks that tree with a stack (numba's on-disk cache does not hold recursive functions).
    """
    if stop - start <= PAIRWISE_BLOCK:
        return block_sum(values, start, stop)
    depth = 3 * 64  # tasks on the stack never exceed 2 per level of halving, plus one
    starts, stops, combine = np.empty(depth, np.int64), np.empty(depth, np.int64), np.empty(depth, np.bool_)
    sums = np.empty(depth)
    tasks, results = 1, 0
    starts[0], stops[0], combine[0] = start, stop, False
    while tasks:
        tasks -= 1
        first, last = starts[tasks], stops[tasks]
        if combine[tasks]:
            results -= 1
            sums[results - 1] += sums[results]
        elif last - first <= PAIRWISE_BLOCK:
            sums[results] = block_sum(values, first, last)
            results += 1
        else:
            half = (last - first) // 2
            half -= half % 8
            for task_start, task_stop, task_combine in ((first, last, True), (first + half, last, False),
                                                        (first, first + half, False)):
                starts[tasks], stops[tasks], combine[tasks] = task_start, task_stop, task_combine
                tasks += 1
    return sums[0]


@njit(cache=True)
def nan_max(a, b):
    """np.maximum of two floats (NaN wins)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return a if a >= b else b  # noqa: FURB136 - np.maximum's own choice between equal values


@njit(cache=True)
def nan_min(a, b):
    """np.minimum of two floats (NaN wins)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return a if a <= b else b  # noqa: FURB136 - np.minimum's own choice between equal values


@njit(cache=True)
def reversals(offsets, first, kept, level):
    """Most sign changes of a column's entries above ``level`` in magnitude, oldest row ``first`` (sign_flips)."""
    window, columns = offsets.shape
    most = 0
    for j in range(columns):
        flips, last, seen = 0, 0.0, False
        for i in range(kept):
            value = offsets[(first + i) % window, j]
            if abs(value) > level:
                sign = 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)
                if seen and sign != last:
                    flips += 1
                last, seen = sign, True
        most = max(most, flips)
    return most


@njit(cache=True)
def row_level(offsets, row):
    """max |offsets[row]| (np.max of np.abs)."""
    level = abs(offsets[row, 0])
    for j in range(1, offsets.shape[1]):
        level = nan_max(level, abs(offsets[row, j]))
    return level


@njit(cache=True)
def error_means(offsets, energies, first, out):
    """out[1:4]: mean |e|^2 of the oldest and newest half-window, mean row level of the oldest (window full)."""
    window = energies.size
    half = window // 2
    ordered, levels = np.empty(window), np.empty(window)
    for i in range(window):
        row = (first + i) % window
        ordered[i], levels[i] = energies[row], row_level(offsets, row)
    out[1] = pairwise_sum(ordered, 0, half) / half
    out[2] = pairwise_sum(ordered, half, window) / (window - half)
    out[3] = pairwise_sum(levels, 0, half) / half


@njit(cache=True)
def attitude_growth(rpy, attitudes, baseline, counters, baseline_rate):
    """Append |roll|, |pitch|; the gait-cycle mean's growth above the baseline, and the baseline's step (rad)."""
    cycle = attitudes.shape[0]
    row = counters[ATTITUDES_NEXT]
    attitudes[row, 0], attitudes[row, 1] = abs(rpy[0]), abs(rpy[1])
    counters[ATTITUDES_NEXT] = (row + 1) % cycle
    kept = min(counters[ATTITUDES_KEPT] + 1, cycle)
    counters[ATTITUDES_KEPT] = kept
    first = (counters[ATTITUDES_NEXT] - kept) % cycle
    roll, pitch = attitudes[first, 0], attitudes[first, 1]
    for i in range(1, kept):
        roll += attitudes[(first + i) % cycle, 0]
        pitch += attitudes[(first + i) % cycle, 1]
    roll, pitch = roll / kept, pitch / kept
    if counters[HAS_BASELINE] == 0:
        baseline[0], baseline[1] = roll, pitch
        counters[HAS_BASELINE] = 1
    growth = nan_max(roll - baseline[0], pitch - baseline[1])
    rising_roll, rising_pitch = baseline_rate * (roll - baseline[0]), baseline_rate * (pitch - baseline[1])
    baseline[0] = nan_min(roll, baseline[0] + rising_roll)
    baseline[1] = nan_min(pitch, baseline[1] + rising_pitch)
    return growth


@njit(cache=True)
def median(values):
    """np.median of a 1-D array (NaN if any is NaN)."""
    for value in values:
        if math.isnan(value):
            return value
    ordered = np.sort(values)
    middle = ordered.size // 2
    if ordered.size % 2:
        return ordered[middle]
    return (ordered[middle - 1] + ordered[middle]) / 2


@njit(cache=True)
def slip_acceleration(velocity, times, slip_window_s):
    """Median |dv/dt| of the horizontal velocity (columns 1, 2) over the slip window, m/s^2 (HarmGuard's)."""
    count = times.size
    if count == 0:
        return 0.0
    cutoff = times[count - 1] - slip_window_s - HALF_SAMPLE_S
    recent = np.empty(count, np.int64)
    kept = 0
    for i in range(count):
        if times[i] >= cutoff:
            recent[kept] = i
            kept += 1
    rates = np.empty(max(kept - 1, 0))
    moving = 0
    for i in range(kept - 1):
        a, b = recent[i], recent[i + 1]
        step = times[b] - times[a]
        if step > 0.0:
            dx, dy = velocity[b, 1] - velocity[a, 1], velocity[b, 2] - velocity[a, 2]
            rates[moving] = np.sqrt(dx * dx + dy * dy) / step
            moving += 1
    if moving == 0:
        return 0.0
    return median(rates[:moving])


@njit(cache=True)
def guard_measures(offset_row, bounds, energy, rpy, velocity, times, offsets, energies, attitudes, baseline, counters,
                   large_level, baseline_rate, slip_window_s, out):
    """Append this tick to the rings (in place) and write every sign's measure into ``out`` (MEASURES,)."""
    window, columns = offsets.shape
    row = counters[NEXT]
    for j in range(columns):
        offsets[row, j] = offset_row[j] / bounds[j]
    energies[row] = energy
    counters[NEXT] = (row + 1) % window
    kept = min(counters[KEPT] + 1, window)
    counters[KEPT] = kept
    first = (counters[NEXT] - kept) % window
    out[0] = reversals(offsets, first, kept, large_level)
    if kept >= window:
        error_means(offsets, energies, first, out)
    else:
        out[1] = out[2] = out[3] = np.nan
    out[4] = row_level(offsets, row)
    out[5] = attitude_growth(rpy, attitudes, baseline, counters, baseline_rate)
    out[6] = nan_max(abs(rpy[0]), abs(rpy[1]))
    out[7] = slip_acceleration(velocity, times, slip_window_s)


@njit(cache=True)
def ramp_and_scale(gain, rate, tape):
    """(gains over the tape: the ramp continued from ``gain`` at ``rate`` per step within [0, 1] as np.clip does,
    the tape with row i times gains[i], whether any of it is non-zero): HarmGuard._ramp's gains and its apply."""
    horizon, columns = tape.shape
    gains, scaled = np.empty(horizon), np.empty_like(tape)
    nonzero = False
    for k in range(horizon):
        step_gain = min(max(gain + rate * k, 0.0), 1.0)
        gains[k] = step_gain
        for j in range(columns):
            value = tape[k, j] * step_gain
            scaled[k, j] = value
            nonzero = nonzero or value != 0.0
    return gains, scaled, nonzero


@njit(cache=True)
def scale_tape(tape, gains):
    """(tape with row i times gains[i], whether any entry is non-zero): HarmGuard.apply's product and ``any``."""
    scaled = np.empty_like(tape)
    nonzero = False
    for i in range(tape.shape[0]):
        for j in range(tape.shape[1]):
            value = tape[i, j] * gains[i]
            scaled[i, j] = value
            nonzero = nonzero or value != 0.0
    return scaled, nonzero
