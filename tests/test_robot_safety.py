"""Robot-side safety checker: the rules' table, the hold before leaving fallback, fallback and e-stop in closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adapter.policy import PolicyOutput, PolicyStatus, TapeSource
from robot_sim.command_mux import CommandMux, CommandTape, TapeOutcome
from robot_sim.estimator import StateEstimate
from robot_sim.scenario import load_scenario
from robot_sim.safety import SafeMux, SafetyChecker, SafetyConfig, SafetyReason, check_command, check_state
from robot_sim.simulation import RobotStatus, build_simulation
from tools.pipeline.closed_loop import constant_command, run_closed_loop

CONFIG = SafetyConfig()
ZERO = np.zeros(3)


def estimate(rpy=(0.0, 0.0, 0.0), position=(0.0, 0.0, 0.3)) -> StateEstimate:
    """A level, resting estimate with the given roll, pitch, yaw and position."""
    fields = {f.name: np.zeros(3) for f in dataclasses.fields(StateEstimate)}
    fields.update(position=np.array(position, dtype=float), rpy=np.array(rpy, dtype=float),
                  quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]))
    return StateEstimate(**fields)


@pytest.mark.parametrize("state, reason", [
    (estimate(rpy=(0.6, 0.0, 0.0)), SafetyReason.ROLL),
    (estimate(rpy=(0.0, -0.6, 0.0)), SafetyReason.PITCH),
    (estimate(position=(np.nan, 0.0, 0.3)), SafetyReason.NON_FINITE_ESTIMATE),
    (estimate(rpy=(0.4, -0.4, 3.0)), None),
])
def test_each_state_rule_trips_with_its_reason(state, reason):
    assert check_state(CONFIG, state) is reason


@pytest.mark.parametrize("delta, previous, reason", [
    ((0.0, 0.7, 0.0), (0.0, 0.6, 0.0), SafetyReason.DELTA_U_LIMIT),  # beyond 0.6 m/s on vx
    ((0.0, 0.0, -0.45), (0.0, 0.0, -0.4), SafetyReason.DELTA_U_LIMIT),
    ((0.0, 0.3, 0.0), ZERO, SafetyReason.DELTA_U_RATE),  # 0.3 m/s in one tick, limit 0.25
    ((0.0, 0.0, -0.2), (0.0, 0.0, 0.2), SafetyReason.DELTA_U_RATE),  # sign reversal of 0.4
    ((0.0, 0.0, 0.0), (0.0, 0.5, 0.4), None),  # back to zero at once is allowed
    ((0.0, 0.1, 0.0), (0.0, 0.5, 0.0), None),  # towards zero
    ((0.4, 0.2, 0.2), ZERO, None),  # within every step limit
])
def test_each_command_rule_trips_with_its_reason(delta, previous, reason):
    assert check_command(CONFIG, np.array(delta), np.array(previous)) is reason


def test_fallback_holds_until_the_state_is_ok_for_hold_s():
    checker = SafetyChecker(SafetyConfig(hold_s=1.0))
    tilted, level, delta = estimate(rpy=(0.6, 0.0, 0.0)), estimate(), np.array([0.0, 0.1, 0.0])
    assert np.array_equal(checker.check(0.0, level, delta), delta) and not checker.fallback
    assert np.array_equal(checker.check(0.1, tilted, delta), ZERO)
    assert checker.fallback and checker.reason is SafetyReason.ROLL
    checker.check(0.5, tilted, ZERO)  # still tilted: the hold starts again
    checker.check(1.49, level, ZERO)
    assert checker.fallback
    assert np.array_equal(checker.check(1.5, level, ZERO), ZERO)  # du was zero in fallback: rate rule passes
    assert not checker.fallback and checker.reason is None and checker.failures == 1


def test_disabled_checker_passes_everything():
    checker = SafetyChecker(SafetyConfig(enabled=False))
    delta = np.array([0.0, 5.0, 0.0])
    assert np.array_equal(checker.check(0.0, estimate(rpy=(1.0, 1.0, 0.0)), delta), delta)
    assert not checker.fallback


def test_safe_mux_drops_the_tape_and_ignores_tapes_in_fallback():
    mux = SafeMux(CommandMux(), SafetyChecker())
    jump = CommandTape(1, 0, 0, 0.02, np.tile([0.0, 0.3, 0.0], (5, 1)))
    assert mux.offer(jump, 0) is TapeOutcome.ACCEPTED
    output = mux.command(np.array([0.0, 1.0, 0.0]), 0, estimate())
    assert mux.fallback and mux.checker.reason is SafetyReason.DELTA_U_RATE
    assert np.array_equal(output.command_total, [0.0, 1.0, 0.0]) and not output.tape_playing
    assert mux.mux.current_tape is None
    assert mux.offer(CommandTape(2, 1, 2000, 0.02, np.zeros((5, 3))), 2000) is None


class ScriptedPolicy:
    """Sends a fixed tape in a time window and zero tapes otherwise; records whether the robot was OK."""

    def __init__(self, tape_row, start_s: float, stop_s: float):
        self.tape_row, self.start_s, self.stop_s = np.asarray(tape_row, dtype=float), start_s, stop_s
        self.seen: list[tuple[float, bool]] = []

    def reset(self) -> None:
        """Nothing to forget."""

    def act(self, observation) -> PolicyOutput:
        """The scripted tape for this observation."""
        self.seen.append((observation.time_s, observation.robot_ok))
        row = self.tape_row if self.start_s <= observation.time_s < self.stop_s else np.zeros(3)
        return PolicyOutput(np.tile(row, (10, 1)), PolicyStatus(), TapeSource.SCRIPTED)


def _not_ok_span(policy: ScriptedPolicy) -> tuple[float, float]:
    """First and last time the policy saw the robot not OK."""
    times = [t for t, ok in policy.seen if not ok]
    return times[0], times[-1]


def test_a_jumping_tape_puts_the_robot_in_fallback_and_back():
    sim = build_simulation(load_scenario(), 0)
    sim.reset()
    policy = ScriptedPolicy([0.0, 0.3, 0.0], 0.5, 0.8)  # a 0.3 m/s step: beyond the 0.25 per tick rate rule
    record, fell = run_closed_loop(sim, policy, constant_command([0.0, 0.5, 0.0]), 3.0)
    first, last = _not_ok_span(policy)
    assert not fell
    assert 0.5 <= first <= 0.54 and 1.45 <= last <= 1.56  # one hold of 1 s, then OK again
    arrays = record.arrays()
    assert np.all(arrays["du_vx"] == 0.0)  # the jump never played


def test_a_tilted_state_puts_the_robot_in_fallback_and_back():
    kick = [{"time_s": 1.0, "impulse_ns": [0.0, 6.0, 0.0], "frame": "heading"}]
    scenario = load_scenario(overrides={"disturbances": {"impulses": kick}, "safety": {"max_roll_rad": 0.09}})
    sim = build_simulation(scenario, 0)
    sim.reset()
    policy = ScriptedPolicy([0.0, 0.0, 0.0], 0.0, 0.0)
    _, fell = run_closed_loop(sim, policy, constant_command([0.0, 0.5, 0.0]), 4.0)
    first, last = _not_ok_span(policy)
    assert not fell
    assert 1.0 < first < 1.3 and last < 3.5 and policy.seen[-1][1]


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_estop_sits_the_robot_down_slowly_without_a_fall_and_latches(backend):
    sim = build_simulation(load_scenario(), 0, backend)
    sim.reset()
    for _ in range(250):
        sim.step(np.array([0.0, 0.5, 0.0]))
    standing = sim.ground_truth().position_m[2]
    sim.estop()
    heights = []
    for _ in range(1000):  # 2 s
        state = sim.step(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.3, 0.0]))  # commands ignored
        heights.append(sim.ground_truth().position_m[2])
        assert state.status is RobotStatus.ESTOP
    assert not sim.fallen
    assert heights[50] > standing - 0.06  # slow: less than 6 cm in the first 0.1 s
    assert heights[-1] < 0.1  # sat down
    assert np.all(state.command_total == state.command_operator)  # no tape plays in e-stop
    assert sim.reset().status is RobotStatus.OK and not sim.estopped


def test_the_tick_that_leaves_fallback_still_checks_the_command():
    """Leaving fallback after the hold does not let a jumping delta_u through unchecked."""
    checker = SafetyChecker(SafetyConfig(hold_s=0.01))
    level = estimate()
    checker.check(0.0, estimate(rpy=(0.9, 0.0, 0.0)), np.zeros(3))
    assert checker.fallback
    played = checker.check(0.1, level, np.array([0.0, 0.5, 0.0]))  # hold over, but a 0.5 m/s jump from zero
    assert checker.fallback and np.all(played == 0.0) and checker.reason is not None
