"""The DMDc-MPC's command-change rate limit: the tightened rate rows, against an MPC built with that rate."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.command_change import CommandChangeWatch
from adapter.dmdc_mpc import DmdcMpc, MpcConfig, MpcStatus
from adapter.policy import make_policy

BOUND, STEP_S = 0.5, 0.02
# Stable 2-state, 1-input system; a large initial error drives the tape against its rate rows.
A, B = np.array([[0.9, 0.2], [0.0, 0.8]]), np.array([[0.1], [1.0]])
Q, R = np.diag([1.0, 0.5]), np.array([[0.1]])
FULL_RATE = 10.0  # /s: 0.2 per step
CHANGE_RATE = 2.5  # /s: 0.05 per step
INITIAL_STATE = np.array([2.0, -1.0])
PLAYING = np.array([0.1])


def make(rate: float | None, change_rate: float | None = None) -> DmdcMpc:
    """The MPC under test on the small system."""
    config = MpcConfig(horizon_steps=6, step_s=STEP_S, max_offset=(BOUND,),
                       max_offset_rate=None if rate is None else (rate,),
                       command_change_offset_rate=None if change_rate is None else (change_rate,),
                       absolute_tolerance=1e-9, relative_tolerance=1e-9)
    return DmdcMpc(A, B, Q, R, np.array([BOUND]), config)


def test_while_the_command_changes_the_tape_is_the_one_of_an_mpc_built_with_the_slower_rate():
    mpc = make(FULL_RATE, CHANGE_RATE)
    changing = mpc.solve(INITIAL_STATE, PLAYING, command_changing=True)
    oracle = make(CHANGE_RATE).solve(INITIAL_STATE, PLAYING)
    assert changing.status == MpcStatus.SOLVED == oracle.status
    np.testing.assert_allclose(changing.tape, oracle.tape, atol=1e-7)
    steps = np.abs(np.diff(np.concatenate([PLAYING, changing.tape[:, 0]])))
    assert steps.max() == pytest.approx(CHANGE_RATE * STEP_S, abs=1e-7)  # the slower rate binds


def test_under_a_steady_command_the_full_rate_applies():
    steady = make(FULL_RATE, CHANGE_RATE).solve(INITIAL_STATE, PLAYING, command_changing=False)
    oracle = make(FULL_RATE).solve(INITIAL_STATE, PLAYING)
    np.testing.assert_allclose(steady.tape, oracle.tape, atol=1e-7)
    steps = np.abs(np.diff(np.concatenate([PLAYING, steady.tape[:, 0]])))
    assert steps.max() > 2 * CHANGE_RATE * STEP_S  # faster than the command-change rate allows


def test_a_command_change_rate_without_rate_rows_is_refused_with_a_way_out():
    with pytest.raises(ValueError, match="needs max_offset_rate"):
        make(None, CHANGE_RATE)
    with pytest.raises(ValueError, match="command_change_offset_rate must be 1 positive"):
        make(FULL_RATE, -1.0)


def test_the_framework_default_slows_command_changes_and_the_old_path_stays_an_option():
    assert make_policy("mpc").config.mpc.command_change_offset_rate == (2.0, 0.5, 0.5)
    old = make_policy("mpc", {"mpc": {"command_change_offset_rate": None}})
    assert old.config.mpc.command_change_offset_rate is None
    assert old.config.mpc.max_offset_rate == (4.0, 1.0, 1.0)


def test_a_command_counts_as_changing_for_the_hold_after_it_moves_but_the_first_one_does_not():
    watch = CommandChangeWatch(hold_s=1.0, tolerance=0.01)
    assert not watch.changing(0.0, np.array([0.0, 0.5, 0.0]))  # the run starts on it
    assert not watch.changing(0.5, np.array([0.0, 0.505, 0.0]))  # within tolerance
    assert watch.changing(1.0, np.array([0.0, 0.5, 0.4]))
    assert watch.changing(1.98, np.array([0.0, 0.5, 0.4]))
    assert not watch.changing(2.0, np.array([0.0, 0.5, 0.4]))
    watch.reset()
    assert not watch.changing(3.0, np.array([0.0, 0.0, 0.0]))
