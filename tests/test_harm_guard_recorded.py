"""The do-no-harm guard on sequences recorded from the simulation (tests/data/guard_*.npz).

- guard_slippery_kick_fall.npz: forward trot at 1 m/s on friction 0.3 with the Figure 6 kicks (seed 0
  of the kick phases), `mpc` with the guard off, from 13 s to its fall at 15.94 s after the third kick.
  Each sign must trip on it before the fall.
- guard_load_startup.npz: the first 3 s of the forward trot at 1 m/s with 2 kg folded into the trunk
  0.03/0.05/0.03 m off its centre (`mpc`, seed 0): the stand-up leaves the robot rolled 22 deg and its
  feet slide. The guard must engage within seconds and stay engaged.
- guard_gravity_sway.npz: the first 8 s of Figure 4's matched run (forward trot at 1 m/s, g_y = 1.5 sin(2 pi
  t / 3) m/s^2, seed 0; `python -m tools.paper.guard_record gravity_sway`): the base controller's own roll
  sway, du at rest (the MPC comes on at 20 s). No sign shows; the guard must engage and stay engaged.

Each file holds, per adapter tick, the guard's inputs: time_s, the MPC's proposed tape, the error, the
estimated roll/pitch/yaw and the last 101 velocity samples with their times (recorded by wrapping
HarmGuard.update in an in-process run; the start of a run pads the history with its first sample).
"""

import pathlib

import numpy as np
import pytest

from adapter.harm_guard import GuardReason, HarmGuard, HarmGuardConfig

DATA = pathlib.Path(__file__).parent / "data"
BOUNDS = np.array([0.5, 0.5, 0.4])  # FrameworkConfig's MPC |du| box
STEP_S = 0.02
FALL_S = 15.94  # the recorded run fell here
KICK_S = 15.0  # the third kick lands just after this


def _replay(name: str, config: HarmGuardConfig = HarmGuardConfig()) -> list:
    """(time, decision, |roll|,|pitch| max) per tick of a recorded sequence through a fresh guard."""
    data = np.load(DATA / name)
    guard = HarmGuard(config, BOUNDS, STEP_S)
    out = []
    for i, t in enumerate(data["time_s"]):
        decision = guard.update(float(t), data["tape"][i], data["error"][i], data["rpy"][i],
                                data["velocity_history"][i].astype(float), data["time_history"][i])
        out.append((float(t), decision, float(np.max(np.abs(data["rpy"][i][:2])))))
    return out


@pytest.fixture(scope="module")
def slippery():
    return _replay("guard_slippery_kick_fall.npz")


def _first(replay, reason: GuardReason, after_s: float = KICK_S) -> float | None:
    """Time of the first tick after ``after_s`` at which ``reason`` is a present sign (not only latched)."""
    return next((t for t, d, _ in replay if t > after_s and reason in d.reasons and GuardReason.SETTLING not in d.reasons),
                None)


def test_the_guard_is_engaged_on_the_slippery_ground_before_the_kick(slippery):
    assert all(d.engaged for t, d, _ in slippery if 14.5 <= t < KICK_S)


def test_slip_trips_on_the_recorded_slippery_kick(slippery):
    t = _first(slippery, GuardReason.SLIP)
    assert t is not None and t < FALL_S - 0.5


def test_error_growth_trips_on_the_recorded_slippery_kick(slippery):
    t = _first(slippery, GuardReason.ERROR_GROWTH)
    assert t is not None and t < FALL_S


def test_attitude_growth_trips_below_the_hard_limit_on_the_recorded_slippery_kick(slippery):
    grown = [t for t, d, attitude in slippery if t > KICK_S and GuardReason.ATTITUDE in d.reasons
             and GuardReason.SETTLING not in d.reasons and attitude < HarmGuardConfig().max_attitude_rad]
    assert grown and grown[0] < FALL_S


def test_chatter_trips_on_the_recorded_slippery_kick(slippery):
    t = _first(slippery, GuardReason.CHATTER)
    assert t is not None and t <= FALL_S


def test_a_recorded_start_up_under_a_load_does_not_latch_the_guard():
    replay = _replay("guard_load_startup.npz")
    engaged_at = next(t for t, d, _ in replay if d.engaged)
    assert engaged_at < 2.5
    assert all(d.engaged and d.reasons == GuardReason.NONE for t, d, _ in replay if t >= engaged_at)
    assert max(attitude for t, _, attitude in replay if t < 0.5) > np.radians(20.0)  # the start-up really tilts


def test_a_recorded_sway_without_adaptation_does_not_hold_the_guard_off():
    """Its gait-cycle mean roll rises above the clear level within every second; only an attitude trip's own
    settling waits for that level (before, this sway held the guard in SETTLING through all 40 s of Figure 4,
    and through these 8 s)."""
    replay = _replay("guard_gravity_sway.npz")
    engaged_at = next(t for t, d, _ in replay if d.engaged)
    assert engaged_at < 2.5 and all(d.engaged for t, d, _ in replay if t >= engaged_at)
