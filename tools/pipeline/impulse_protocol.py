"""The paper's impulse protocol (Figure 6): operating points, kick times and sizes, the two DMDc-MPC forms,
and the post-kick score. Shared by the Figure 6 runs in process and over LCM, the demo and the fault sweeps.
"""

from __future__ import annotations

import numpy as np

KICK_TIMES_S = (5.0, 10.0, 15.0, 20.0)
KICK_NS = 4.5
KICK_PHASE_STREAM = 0x6B1C  # seeds the kick phases apart from the robot's own noise stream
RESPONSE_WINDOW_S = 2.0  # after each kick: peak and mean tracking error
BEFORE_KICK_S = 1.0  # the pre-kick level of the error: its median over this long before the kick
SMOOTHING_S = 0.26  # one trot cycle: the decay is read off the error averaged over the gait's own ripple
TIME_DECIMALS = 6  # times are compared to the microsecond, the robot clock's unit
# Figure 6 operating points: command [wz, vx, vy] and the axis the impulse pushes along.
OPERATING_POINTS = {
    "lateral_trot": ((0.0, 0.0, 0.33), "vx"),
    "forward_trot": ((0.0, 1.0, 0.0), "vy"),
    "turn": ((0.33, 1.0, 0.0), "vy"),
}
# The DMDc-MPC's two forms: "free" optimises the tape's first step too; "paper" holds it at the tape in flight.
PAPER_FORMS = {"free": {"mpc": {"fix_first_step": False}}, "paper": {"mpc": {"fix_first_step": True}}}


def trot_period_s() -> float:
    """One gait cycle of the default trot (segments x MPC steps x control period), 0.26 s."""
    from robot_sim.locomotion import LocomotionConfig
    from robot_sim.scenario import ScenarioConfig
    config = LocomotionConfig()
    return config.gait.segments * config.mpc.iterations_between_mpc * ScenarioConfig().control_dt_s


def kick_times(seed: int | None = None) -> tuple[float, ...]:
    """The kick times: the paper's 5, 10, 15 and 20 s, each delayed by a seeded part of one gait cycle.

    Without the delay a seed changes only the sensor noise, and every run meets each kick at the same
    gait phase, so the spread over seeds says nothing about where in the stride a push lands. With
    ``seed`` each kick lands at a phase drawn uniformly over one trot cycle, on the 2 ms control grid;
    ``None`` gives the nominal times (the demo and the other tools keep those).
    """
    if seed is None:
        return KICK_TIMES_S
    from robot_sim.scenario import ScenarioConfig
    tick = ScenarioConfig().control_dt_s
    steps = np.random.default_rng([KICK_PHASE_STREAM, seed]).integers(0, round(trot_period_s() / tick),
                                                                        len(KICK_TIMES_S))
    return tuple(round(t + int(k) * tick, TIME_DECIMALS) for t, k in zip(KICK_TIMES_S, steps))


def impulse_schedule(axis: str, seed: int | None = None) -> list[dict]:
    """The paper's kicks: +J at 5 and 10 s, -J at 15 and 20 s, along the robot's x or y.

    With ``seed`` the kicks land at seeded gait phases (``kick_times``); pass the same seed to
    ``kick_response`` through ``kick_times(seed)``.
    """
    direction = np.array([1.0, 0.0, 0.0]) if axis == "vx" else np.array([0.0, 1.0, 0.0])
    signs = (1.0, 1.0, -1.0, -1.0)
    return [{"time_s": t, "impulse_ns": (s * KICK_NS * direction).tolist(), "frame": "heading"}
            for t, s in zip(kick_times(seed), signs)]


def kick_response(arrays: dict, axis: str, kicks: tuple[float, ...] = KICK_TIMES_S) -> dict:
    """Peak and mean absolute tracking error along ``axis`` in the window after each kick inside the run.

    The window is [kick, kick + 2 s) on times rounded to the microsecond: an in-process run's times are
    sums of float steps (9.999999999998 for 10 s), which would drop the sample at the kick itself.
    """
    t = np.round(arrays["time_s"], TIME_DECIMALS)
    error = np.abs(arrays[f"true_{axis}"] - arrays[f"u_{axis}"])
    peaks, means, halves = [], [], []
    for kick in kicks:
        window = (t >= kick) & (t < kick + RESPONSE_WINDOW_S)
        if not window.any():  # a run shorter than the kick schedule
            continue
        peaks.append(float(error[window].max()))
        means.append(float(error[window].mean()))
        before = (t >= kick - BEFORE_KICK_S) & (t < kick)
        halves.append(time_to_half(t[window] - kick, error[window], float(np.median(error[before])) if before.any()
                                   else 0.0))
    return {"peak": peaks, "mean": means, "peak_avg": float(np.mean(peaks)), "mean_avg": float(np.mean(means)),
            "time_to_half_s": halves}


def time_to_half(since_kick_s: np.ndarray, error: np.ndarray, level_before: float) -> float:
    """Seconds from the kick until the error, averaged over one trot cycle, is half-way back from its peak to
    ``level_before``; the window's length when it never is (a slower decay is not shortened by censoring)."""
    if since_kick_s.size < 2:
        return float(RESPONSE_WINDOW_S)
    step = float(np.median(np.diff(since_kick_s)))
    width = max(1, int(round(SMOOTHING_S / step)))
    kernel = np.ones(width)
    smooth = np.convolve(error, kernel, mode="same") / np.convolve(np.ones_like(error), kernel, mode="same")
    peak = int(np.argmax(smooth))
    half = level_before + 0.5 * (smooth[peak] - level_before)
    below = np.flatnonzero(smooth[peak:] <= half)
    return float(since_kick_s[peak + below[0]]) if below.size else float(RESPONSE_WINDOW_S)

