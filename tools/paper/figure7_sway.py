"""Figure 7's sway measure: the lateral pulse protocol, the sway envelope, and each run's per-pulse scores.

The lateral tracking error e = v_y (ground truth) - u_y is band-passed around the box's lateral
sloshing frequency and its envelope taken (Hilbert), stretch by stretch between pulse edges. Per
pulse, from ``RETURN_S`` after it ends: the sway amplitude, how long the envelope stays above a
threshold (twice the undisturbed trot's envelope, at least ``THRESHOLD_MIN_MPS``) and its decay time
constant; and the paper's curve, |e| averaged over a trailing 0.5 s. ``tools.paper.figure7`` runs
the experiment and makes the claims from these scores.
"""

from __future__ import annotations

import numpy as np

from common.timing import ADAPTER_PERIOD_S
from tools.paper.slosh_on_robot import BAND_HALF_WIDTH, BAND_ORDER, BAND_WIDE, band_envelope

PULSE_TIMES_S = (5.0, 10.0, 15.0, 20.0)
PULSE_WIDTH_S = 0.5
DURATION_S = 25.0  # the last pulse ends at 20.5 s; 4.5 s of sway after it, as after the others
UNDISTURBED = "undisturbed"  # the base controller alone, no pulses: the trot's own level in the band
MEASURES = {"current": ("undisturbed_run", (BAND_HALF_WIDTH, BAND_ORDER)),  # floor source, (band half width, order)
            "previous": ("before_first_pulse", BAND_WIDE)}
AVERAGING_WINDOW_S = 0.5  # the paper's filter of the plotted tracking error
FLOOR_WINDOW_S = (2.0, 4.0)  # undisturbed trot with the box, before the first pulse
THRESHOLD_OVER_FLOOR = 2.0
THRESHOLD_MIN_MPS = 0.005  # a sway envelope under 5 mm/s is not counted as a sway, however quiet the trot
RETURN_S = 1.0  # after a pulse ends the robot takes about 1 s back to the command: the sway is scored after it
GUARD_S = 0.5  # and up to this long before the next pulse (edge of the filtered stretch)
AMPLITUDE_WINDOW_S = (RETURN_S, 3.0)  # after the pulse ends: sway amplitude and decay fit


def sway_envelope(t: np.ndarray, error: np.ndarray, frequency_hz: float,
                  band: tuple[float, int] = (BAND_HALF_WIDTH, BAND_ORDER)) -> np.ndarray:
    """Envelope of ``error`` (50 Hz) band-passed around ``frequency_hz``, zero phase, piece by piece.

    Each stretch between a pulse's start and end and the next is filtered on its own, so a pulse
    cannot reach back through the zero-phase filter and the Hilbert transform into the sway before it.
    """
    edges = sorted({*PULSE_TIMES_S, *(k + PULSE_WIDTH_S for k in PULSE_TIMES_S)})
    piece = np.searchsorted(edges, t, side="right")
    envelope = np.empty_like(error)
    for index in np.unique(piece):
        mask = piece == index
        envelope[mask] = band_envelope(error[mask], frequency_hz, 1.0 / ADAPTER_PERIOD_S, *band)
    return envelope


def trailing_mean(values: np.ndarray, window_s: float) -> np.ndarray:
    """Trailing moving average over ``window_s`` of a 50 Hz signal (shorter at the start)."""
    width = max(1, int(round(window_s / ADAPTER_PERIOD_S)))
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    index = np.arange(1, len(values) + 1)
    return (cumulative[index] - cumulative[np.maximum(index - width, 0)]) / np.minimum(index, width)


def undisturbed_level(t: np.ndarray, envelope: np.ndarray, window_s: tuple[float, float] = FLOOR_WINDOW_S) -> float:
    """Median sway envelope over ``window_s`` (default: the trot before the first pulse)."""
    window = (t >= window_s[0]) & (t < window_s[1])
    return float(np.median(envelope[window]))


def sway_threshold(outputs: dict, seed: int, name: str, frequency_hz: float, measure: str) -> float:
    """Twice the undisturbed trot's envelope (at least THRESHOLD_MIN_MPS), from the floor source of ``measure``."""
    floor_source, band = MEASURES[measure]
    if floor_source == "undisturbed_run":
        arrays, window = outputs[(seed, name, UNDISTURBED)][0], (PULSE_TIMES_S[0], DURATION_S)
    else:
        arrays, window = outputs[(seed, name, "without")][0], FLOOR_WINDOW_S
    envelope = sway_envelope(arrays["time_s"], arrays["true_vy"] - arrays["u_vy"], frequency_hz, band)
    return max(THRESHOLD_OVER_FLOOR * undisturbed_level(arrays["time_s"], envelope, window), THRESHOLD_MIN_MPS)


def pulse_sway(t: np.ndarray, envelope: np.ndarray, threshold: float) -> list[dict]:
    """Per pulse: sway amplitude, seconds the envelope stays above ``threshold``, decay time constant."""
    ends = [k + PULSE_WIDTH_S for k in PULSE_TIMES_S]
    stops = [*PULSE_TIMES_S[1:], float(t[-1]) + GUARD_S]
    return [_one_pulse(t, envelope, threshold, end, stop - GUARD_S) for end, stop in zip(ends, stops)]


def _one_pulse(t: np.ndarray, envelope: np.ndarray, threshold: float, end: float, stop: float) -> dict:
    """Sway after the pulse that ends at ``end``, scored from ``end + RETURN_S`` to ``stop``.

    ``sway_s`` is the last time after the pulse's end that the envelope is above ``threshold``
    (``RETURN_S`` when it is below from the start of scoring); ``censored`` when it is still above at ``stop``.
    """
    scored = (t >= end + RETURN_S) & (t < stop)
    times, values = t[scored] - end, envelope[scored]
    above = np.flatnonzero(values > threshold)
    fit = (times >= AMPLITUDE_WINDOW_S[0]) & (times < AMPLITUDE_WINDOW_S[1])
    slope = np.polyfit(times[fit], np.log(np.maximum(values[fit], 1e-9)), 1)[0]
    return {"amplitude_mps": float(values[fit].mean()),
            "sway_s": float(times[above[-1]]) if above.size else RETURN_S,
            "censored": bool(above.size and above[-1] == len(values) - 1),
            "decay_time_constant_s": float(-1.0 / slope) if slope < 0 else None}  # None: no decay


def _median_or_none(values: list) -> float | None:
    """Median of the values that are not None; None when there are none."""
    known = [v for v in values if v is not None]
    return float(np.median(known)) if known else None


def score_run(arrays: dict, frequency_hz: float, threshold: float,
              band: tuple[float, int] = (BAND_HALF_WIDTH, BAND_ORDER)) -> dict:
    """Everything Figure 7 reports about one run."""
    t, error = arrays["time_s"], arrays["true_vy"] - arrays["u_vy"]
    envelope = sway_envelope(t, error, frequency_hz, band)
    averaged = trailing_mean(np.abs(error), AVERAGING_WINDOW_S)
    pulses = pulse_sway(t, envelope, threshold)
    paper_curve = [float(averaged[(t >= k + PULSE_WIDTH_S) & (t < k + 3.0)].mean()) for k in PULSE_TIMES_S]
    return {
        "undisturbed_envelope_mps": undisturbed_level(t, envelope),
        "pulses": pulses,
        "amplitude_mps": float(np.mean([p["amplitude_mps"] for p in pulses])),
        "sway_s": float(np.mean([p["sway_s"] for p in pulses])),
        "decay_time_constant_s": _median_or_none([p["decay_time_constant_s"] for p in pulses]),
        "censored_pulses": int(sum(p["censored"] for p in pulses)),
        "mean_error_after_pulse": float(np.mean(paper_curve)),
    }
