"""The robot loop's per-tick fast paths against the code they replaced: the safety rules on random, extreme and
non-finite inputs, and the tape check's outcomes."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from robot_sim.command_mux import CommandMux, CommandTape, TapeOutcome
from robot_sim.estimator import StateEstimate
from robot_sim.lcm_bridge import encode_ground_truth, ground_truth_message
from robot_sim.plant import contacts_reference
from robot_sim.safety import (
    SafetyConfig,
    SafetyReason,
    check_command,
    check_command_reference,
    check_state,
    check_state_reference,
)
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

CONFIG = SafetyConfig()
SPECIAL = (0.0, -0.0, np.nan, np.inf, -np.inf, 1e155, -1e200, 1e-300, 0.5, -0.5, 0.49999, 1e308)


def _estimate(rng: np.random.Generator, scale: float) -> StateEstimate:
    """An estimate with every vector random at ``scale`` (some entries special values)."""
    fields = {f.name: rng.normal(0.0, scale, 3) for f in dataclasses.fields(StateEstimate)}
    fields["quat_wxyz"] = rng.normal(0.0, scale, 4)
    for name in ("position", "velocity_world", "rpy", "omega_body", "quat_wxyz"):
        if rng.random() < 0.15:
            fields[name][rng.integers(len(fields[name]))] = rng.choice(SPECIAL)
    return StateEstimate(**fields)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # squares that overflow, on purpose
def test_check_state_equals_its_reference() -> None:
    rng = np.random.default_rng(100)
    reasons = set()
    for scale in (0.01, 0.3, 1.0, 1e100, 1e160):  # the last overflows the sum of squares: all non-finite
        for _ in range(2000):
            estimate = _estimate(rng, scale)
            reason = check_state(CONFIG, estimate)
            assert reason is check_state_reference(CONFIG, estimate)
            reasons.add(reason)
    assert reasons == {None, *SafetyReason.__members__.values()} - {SafetyReason.DELTA_U_LIMIT,
                                                                    SafetyReason.DELTA_U_RATE}


def _delta(rng: np.random.Generator, scale: float) -> np.ndarray:
    """A delta_u at ``scale``, sometimes with special values, sometimes all zero."""
    if rng.random() < 0.1:
        return np.zeros(3)
    delta = rng.normal(0.0, scale, 3)
    if rng.random() < 0.2:
        delta[rng.integers(3)] = rng.choice(SPECIAL)
    return delta


def test_check_command_equals_its_reference() -> None:
    rng = np.random.default_rng(7)
    reasons = set()
    for scale in (0.01, 0.2, 0.5, 2.0):
        for _ in range(4000):
            now = _delta(rng, scale)
            before = now.copy() if rng.random() < 0.3 else _delta(rng, scale)  # the common tick: unchanged
            reason = check_command(CONFIG, now, before)
            assert reason is check_command_reference(CONFIG, now, before), (now, before)
            reasons.add(reason)
    assert reasons == {None, SafetyReason.DELTA_U_LIMIT, SafetyReason.DELTA_U_RATE}


@pytest.mark.parametrize("step_s, rows, outcome", [
    (0.02, [[0.1, 0.1, 0.1]], TapeOutcome.ACCEPTED),
    (np.float64(0.02), [[0.1, 0.1, 0.1]], TapeOutcome.ACCEPTED),
    (float("nan"), [[0.1, 0.1, 0.1]], TapeOutcome.BAD_STEP),
    (float("inf"), [[0.1, 0.1, 0.1]], TapeOutcome.BAD_STEP),
    (1e-7, [[0.1, 0.1, 0.1]], TapeOutcome.BAD_STEP),
    (0.02, [[0.1, np.nan, 0.1]], TapeOutcome.NON_FINITE),
    (0.02, [[0.1, 0.1, -np.inf]], TapeOutcome.NON_FINITE),
    (0.02, [[0.0, 0.0, 0.0], [0.0, 0.61, 0.0]], TapeOutcome.BEYOND_LIMIT),
    (0.02, [[-1.01, 0.0, 0.0]], TapeOutcome.BEYOND_LIMIT),
])
def test_the_tape_check_gives_the_outcome_of_each_rule(step_s, rows, outcome) -> None:
    tape = CommandTape(1, 0, 0, step_s, np.array(rows, dtype=float))
    assert CommandMux()._check(tape, 2000) is outcome


def test_ground_truth_bytes_equal_the_generated_message_over_a_kicked_run() -> None:
    sim = build_simulation(load_scenario("config/scenarios/impulses_fig6.yaml"), seed=2)
    sim.reset()
    rng = np.random.default_rng(5)
    for tick in range(1200):  # the first kick is at 5 s of locomotion: force and torque non-zero in some ticks
        sim.step(np.array([0.0, 1.0, 0.0]), rng.uniform(-0.05, 0.05, 3))
        truth, extra = sim.ground_truth(), sim.plant.disturbance()
        if tick % 7 == 0:
            extra = tuple(rng.normal(0.0, 50.0, 3) for _ in range(3))
        expected = ground_truth_message(truth, tick * 2000, tick, *extra).encode()
        assert encode_ground_truth(truth, tick * 2000, tick, *extra) == expected


def test_ground_truth_contacts_equal_the_pairwise_scan_walking_kicked_and_fallen() -> None:
    sim = build_simulation(load_scenario("config/scenarios/impulses_fig6.yaml"), seed=6)
    sim.reset()
    seen = set()
    for tick in range(4000):
        command = np.array([0.0, 1.0, 0.0]) if tick < 3000 else np.array([3.0, 3.0, 2.0])  # then tip it over
        sim.step(command)
        truth = sim.ground_truth()
        contacts, trunk = contacts_reference(sim.plant)
        np.testing.assert_array_equal(truth.foot_contact, contacts)
        assert truth.trunk_ground_contact is trunk
        seen.add((tuple(contacts.tolist()), trunk))
        if sim.fallen:
            break
    plant = sim.plant
    for height_m in (0.02, 0.05, 0.08):  # the trunk on the ground, legs anywhere
        plant.data.qpos[plant.root_qpos + 2] = height_m
        mujoco.mj_forward(plant.model, plant.data)
        truth, (contacts, trunk) = plant.ground_truth(), contacts_reference(plant)
        np.testing.assert_array_equal(truth.foot_contact, contacts)
        assert truth.trunk_ground_contact is trunk
        seen.add((tuple(contacts.tolist()), trunk))
    assert len(seen) >= 4 and any(trunk for _, trunk in seen)  # several patterns, the trunk's contact among them
