"""The do-no-harm guard on synthetic signals: what trips it, what does not, fade shape and hold time.

Every test runs on the numpy guard and on the fast guard (adapter.harm_guard_fast, compiled measures).
"""

import numpy as np
import pytest

from adapter import guard_kernel
from adapter.harm_guard import GuardReason, HarmGuard, HarmGuardConfig
from adapter.harm_guard_fast import FastHarmGuard

BOUNDS = np.array([0.5, 0.5, 0.4])
STEP_S = 0.02
HORIZON = 10
CALM_HISTORY = np.tile([0.0, 1.0, 0.0], (101, 1))  # leg odometry at a steady 1 m/s


GUARDS = {"numpy": HarmGuard, "fast": lambda *args: FastHarmGuard(*args, kernel=guard_kernel)}
KIND = ["numpy"]  # the guard the running test builds


@pytest.fixture(autouse=True, params=list(GUARDS))
def guard_kind(request):
    """Run the test on each guard."""
    KIND[0] = request.param


def _guard(**options) -> HarmGuard:
    return GUARDS[KIND[0]](HarmGuardConfig(**options), BOUNDS, STEP_S)


def _tick(guard, t, lateral=0.0, error=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), history=CALM_HISTORY):
    tape = np.tile([0.0, 0.0, lateral], (HORIZON, 1))
    return guard.update(t, tape, np.asarray(error, float), np.asarray(rpy, float), history)


def _settle(guard, seconds=2.0):
    """Calm ticks until the guard has engaged and faded in; returns the next time."""
    steps = int(round(seconds / STEP_S))
    for k in range(steps):
        decision = _tick(guard, k * STEP_S, lateral=0.05)
    assert decision.engaged and decision.gains[0] == pytest.approx(1.0)
    return steps * STEP_S


def test_starts_disengaged_and_engages_after_the_hold():
    guard = _guard(hold_s=1.0, fade_in_s=0.5)
    first = _tick(guard, 0.0)
    assert not first.engaged and first.reasons == GuardReason.SETTLING and np.all(first.gains == 0.0)
    times = np.arange(0, 100) * STEP_S
    engaged = [_tick(guard, t).engaged for t in times[1:]]
    assert times[1 + engaged.index(True)] == pytest.approx(1.0)


def test_a_normal_tape_answering_a_kick_does_not_trip():
    guard = _guard()
    t = _settle(guard)
    kick = [-0.4] * 10 + list(np.linspace(-0.4, 0.0, 15)) + [0.02, -0.02] * 10  # one sign, decays, small noise
    for k, lateral in enumerate(kick):
        decision = _tick(guard, t + k * STEP_S, lateral=lateral, error=(0.0, 0.0, 0.3 * lateral))
        assert decision.engaged and decision.reasons == GuardReason.NONE


def test_a_saturated_chattering_tape_trips_and_fades_out_linearly():
    guard = _guard(fade_out_s=0.2)
    t = _settle(guard)
    gains = []
    for k in range(30):
        lateral = 0.4 if (k // 5) % 2 == 0 else -0.4  # at the bound, reversing every 0.1 s
        decision = _tick(guard, t + k * STEP_S, lateral=lateral)
        gains.append(decision.gains[0])
    assert GuardReason.CHATTER in decision.reasons and not decision.engaged
    assert "chatter" in decision.text
    tripped = next(i for i, g in enumerate(gains) if g < 1.0)
    ramp = np.array(gains[tripped:tripped + 10])
    assert np.allclose(np.diff(ramp[ramp > 0.0]), -STEP_S / 0.2)  # 0.1 per tick, 0.2 s to zero
    assert gains[tripped + 9] == pytest.approx(0.0) and gains[-1] == 0.0


def test_gains_over_the_tape_continue_the_ramp():
    guard = _guard(fade_out_s=0.2)
    t = _settle(guard)
    decision = _tick(guard, t, rpy=(0.4, 0.0, 0.0))
    assert np.allclose(decision.gains, np.clip(0.9 - 0.1 * np.arange(HORIZON), 0.0, 1.0))


def test_attitude_beyond_the_hard_limit_trips_and_re_engages_after_the_hold():
    """Premise changed in issue 16: the hard limit is 20 deg (was 12 deg with an 8 deg clear level)."""
    guard = _guard(hold_s=1.0, max_attitude_rad=0.35)
    t = _settle(guard)
    assert GuardReason.ATTITUDE in _tick(guard, t, rpy=(0.4, 0.0, 0.0)).reasons
    engaged_at = next(k for k in range(1, 200) if _tick(guard, t + k * STEP_S, lateral=0.05).engaged)
    assert engaged_at * STEP_S == pytest.approx(1.0 + STEP_S)  # clear from the next tick on, then the hold


def test_a_steady_tilt_under_a_load_is_not_harm():
    """A roll the robot holds (a load off the centre) becomes the baseline: du may act on it."""
    guard = _guard()
    for k in range(500):  # 10 s at a steady 5 deg roll, du acting hard
        decision = _tick(guard, k * STEP_S, lateral=0.3, rpy=(0.09, 0.02, 0.0))
    assert decision.engaged and decision.reasons == GuardReason.NONE


def test_attitude_growing_while_du_acts_trips():
    guard = _guard()
    t = _settle(guard)
    rolls = 0.03 + np.linspace(0.0, 0.2, 25)  # 0.2 rad more roll in 0.5 s, below the hard limit
    reasons = [_tick(guard, t + k * STEP_S, lateral=0.3, rpy=(roll, 0.0, 0.0)).reasons for k, roll in enumerate(rolls)]
    assert GuardReason.ATTITUDE in reasons[-1] and max(rolls) < 0.35


def test_attitude_growing_while_du_rests_does_not_trip():
    """A kick rolls the robot before the tape answers: not the tape's harm."""
    guard = _guard()
    t = _settle(guard)
    rolls = 0.03 + np.linspace(0.0, 0.2, 25)
    reasons = [_tick(guard, t + k * STEP_S, lateral=0.02, rpy=(roll, 0.0, 0.0)).reasons for k, roll in enumerate(rolls)]
    assert all(r == GuardReason.NONE for r in reasons)


def test_after_an_attitude_trip_the_attitude_must_settle_before_re_engaging():
    """The clear level still holds the guard off after the tape's own attitude trip, until the roll settles."""
    guard = _guard(hold_s=1.0)
    t = _settle(guard)
    rolls = 0.03 + np.linspace(0.0, 0.2, 25)
    for k, roll in enumerate(rolls):  # du acting hard while the roll grows: ATTITUDE
        decision = _tick(guard, t + k * STEP_S, lateral=0.3, rpy=(roll, 0.0, 0.0))
    assert GuardReason.ATTITUDE in decision.reasons
    t += len(rolls) * STEP_S
    held = [_tick(guard, t + k * STEP_S, lateral=0.02, rpy=(0.23, 0.0, 0.0)).engaged for k in range(10)]
    assert not any(held)  # du rests, no sign, but the roll stays 0.2 rad above its 0.03 baseline for the first ticks
    growth = guard.measures.attitude_growth
    assert growth > HarmGuardConfig().attitude_clear_rad


def test_error_growing_while_the_tape_pushes_hard_trips():
    guard = _guard()
    t = _settle(guard)
    for k in range(20):
        decision = _tick(guard, t + k * STEP_S, lateral=0.35, error=(0.0, 0.0, 0.05 * 1.2 ** k))
    assert GuardReason.ERROR_GROWTH in decision.reasons


def test_sustained_odometry_acceleration_trips_as_slip_and_holds_longer():
    guard = _guard(hold_s=1.0, slip_hold_s=5.0)
    t = _settle(guard)
    swings = np.column_stack([np.zeros(101), np.ones(101), 0.3 * np.sin(np.arange(101) * 2 * np.pi / 25)])
    decision = _tick(guard, t, history=swings)  # about 15 m/s^2 at the median
    assert GuardReason.SLIP in decision.reasons
    engaged_at = next(k for k in range(1, 400) if _tick(guard, t + k * STEP_S).engaged)
    assert engaged_at * STEP_S == pytest.approx(5.0)


def test_one_kick_step_in_the_odometry_is_not_slip():
    guard = _guard()
    step = np.tile([0.0, 1.0, 0.0], (101, 1))
    step[60:, 2] = 0.5  # 0.5 m/s in one sample
    assert guard.slip_acceleration(step) == pytest.approx(0.0)


def test_disabled_guard_passes_the_tape():
    decision = _tick(_guard(enabled=False), 0.0, lateral=0.4, rpy=(1.0, 0.0, 0.0))
    assert decision.engaged and np.all(decision.gains == 1.0)


def test_config_rejects_non_positive_windows():
    with pytest.raises(ValueError, match="fade_out_s"):
        HarmGuardConfig(fade_out_s=0.0)


def test_lost_states_do_not_inflate_the_slip_acceleration():
    """States lost on the link leave longer gaps; each difference is divided by its own time step."""
    times = np.arange(0.0, 0.4, 0.002)
    velocity = np.column_stack([np.zeros_like(times), 3.0 * times, np.zeros_like(times)])  # 3 m/s^2 along x
    kept = np.arange(len(times)) % 3 != 1  # every third state lost
    guard = _guard()
    assert guard.slip_acceleration(velocity, times) == pytest.approx(3.0)
    assert guard.slip_acceleration(velocity[kept], times[kept]) == pytest.approx(3.0)
    assert guard.slip_acceleration(velocity[kept]) > 4.0  # what a fixed 500 Hz step would have read


def test_repeated_slip_doubles_the_hold_and_a_single_one_costs_seconds():
    guard = _guard(hold_s=1.0, slip_hold_s=2.0, slip_hold_max_s=30.0)
    t = _settle(guard)
    swings = np.column_stack([np.zeros(101), np.ones(101), 0.3 * np.sin(np.arange(101) * 2 * np.pi / 25)])
    holds = []
    for _ in range(3):
        assert GuardReason.SLIP in _tick(guard, t, history=swings).reasons
        k = next(k for k in range(1, 2000) if _tick(guard, t + k * STEP_S).engaged)
        holds.append(round(k * STEP_S, 6))
        t += (k + 1) * STEP_S
    assert holds == [2.0, 4.0, 8.0]


def test_a_slip_cuts_the_tape_at_once():
    guard = _guard()
    t = _settle(guard)
    swings = np.column_stack([np.zeros(101), np.ones(101), 0.3 * np.sin(np.arange(101) * 2 * np.pi / 25)])
    assert _tick(guard, t, history=swings).gains[0] == 0.0


def test_slip_during_the_start_up_does_not_latch():
    """Signs before the first engagement only delay it: the hold is hold_s after they clear."""
    guard = _guard(hold_s=1.0, slip_hold_s=2.0)
    swings = np.column_stack([np.zeros(101), np.ones(101), 0.3 * np.sin(np.arange(101) * 2 * np.pi / 25)])
    for k in range(25):  # 0.5 s of start-up slip
        assert GuardReason.SLIP in _tick(guard, k * STEP_S, history=swings).reasons
    engaged_at = next(k for k in range(25, 500) if _tick(guard, k * STEP_S).engaged)
    assert engaged_at * STEP_S == pytest.approx(1.5)


def test_a_start_up_slip_can_be_made_to_hold_the_guard_off():
    """startup_slip_hold_s: the guard before issue 16 (a start-up slip held it off for 30 s) as an option."""
    guard = _guard(hold_s=1.0, startup_slip_hold_s=5.0)
    swings = np.column_stack([np.zeros(101), np.ones(101), 0.3 * np.sin(np.arange(101) * 2 * np.pi / 25)])
    for k in range(25):
        _tick(guard, k * STEP_S, history=swings)
    engaged_at = next(k for k in range(25, 1000) if _tick(guard, k * STEP_S).engaged)
    assert engaged_at * STEP_S == pytest.approx(24 * STEP_S + 5.0)
