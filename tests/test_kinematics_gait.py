"""Leg kinematics and the trot gait clock."""

import numpy as np
import pytest

from robot_sim.gait import GaitConfig, OffsetDurationGait
from robot_sim.kinematics import LegGeometry, foot_position_and_jacobian, inverse_kinematics

GEOMETRY = LegGeometry()
STAND_POSE = np.tile([0.0, -0.8, 1.6], (4, 1))


def test_stand_pose_foot_height_is_published_value():
    position, _ = foot_position_and_jacobian(GEOMETRY, STAND_POSE)
    assert np.allclose(position[:, 2], -0.28, atol=0.003)
    assert np.allclose(position[:, 1], [-0.066, 0.066, -0.066, 0.066])


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.0, 1.0, (4, 3)) + [0.0, -0.5, 1.5]
    _, jacobian = foot_position_and_jacobian(GEOMETRY, q)
    step = 1e-6
    for joint in range(3):
        dq = np.zeros((4, 3)); dq[:, joint] = step
        plus, _ = foot_position_and_jacobian(GEOMETRY, q + dq)
        minus, _ = foot_position_and_jacobian(GEOMETRY, q - dq)
        assert np.allclose((plus - minus) / (2 * step), jacobian[:, :, joint], atol=1e-7)


def test_inverse_kinematics_inverts_forward_kinematics():
    rng = np.random.default_rng(1)
    q = np.column_stack([rng.uniform(-0.5, 0.5, 4), rng.uniform(-1.2, 0.3, 4), rng.uniform(0.4, 2.4, 4)])
    position, _ = foot_position_and_jacobian(GEOMETRY, q)
    assert np.allclose(inverse_kinematics(GEOMETRY, position), q, atol=1e-9)


@pytest.fixture
def trot():
    return OffsetDurationGait(GaitConfig(), ticks_per_segment=13)


def test_trot_pairs_diagonal_legs_with_period_0_26_s(trot):
    assert trot.period_ticks * 0.002 == pytest.approx(0.26)
    for _ in range(trot.period_ticks):
        stance = trot.in_stance()
        assert stance[0] == stance[3] and stance[1] == stance[2] and stance[0] != stance[1]
        trot.advance()


def test_contact_phase_is_zero_mid_swing_and_half_mid_stance(trot):
    """FR is in stance over the first half cycle: mid-stance at 1/4, mid-swing at 3/4 of the period."""
    tick = 1.0 / trot.period_ticks
    phases, stance = [], []
    for _ in range(trot.period_ticks):
        phases.append(trot.contact_phase()[0]); stance.append(trot.in_stance()[0])
        trot.advance()
    phases = np.array(phases)
    assert phases[trot.period_ticks // 4] == pytest.approx(0.5, abs=tick)
    mid_swing = 3 * trot.period_ticks // 4
    assert min(phases[mid_swing], 1 - phases[mid_swing]) <= tick
    assert stance[trot.period_ticks // 4] and not stance[mid_swing]


def test_contact_phase_rises_linearly_and_resets_once_per_cycle(trot):
    phases = []
    for _ in range(trot.period_ticks):
        phases.append(trot.contact_phase()[0])
        trot.advance()
    steps = np.diff(phases)
    assert np.sum(steps < 0) == 1
    assert np.allclose(steps[steps > 0], 1.0 / trot.period_ticks)


def test_mpc_contact_table_starts_with_the_current_segment(trot):
    table = trot.mpc_contact_table(10)
    assert table.shape == (10, 4)
    assert np.array_equal(table[0], trot.in_stance())
    assert np.array_equal(table[:5, 0], [True] * 5) and np.array_equal(table[5:, 0], [False] * 5)
