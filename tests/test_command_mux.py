"""Command mux: tape playback against robot time, late and expired tapes, and rejected tapes."""

from __future__ import annotations

import numpy as np
import pytest

from robot_sim.command_mux import NO_TAPE, CommandMux, CommandMuxConfig, CommandTape, TapeOutcome

STEP_US = 20_000
U = np.array([0.1, 0.5, 0.0])


def tape(answers_utime: int, rows: list[list[float]], sequence: int = 1, step_s: float = 0.02) -> CommandTape:
    """A tape answering the state at ``answers_utime``."""
    return CommandTape(sequence, answers_utime // 2000, answers_utime, step_s, np.array(rows, dtype=float))


def test_no_tape_runs_on_the_operator_command() -> None:
    output = CommandMux().command(U, 0)
    np.testing.assert_array_equal(output.command_total, U)
    assert not output.tape_playing and not output.tape_expired
    assert (output.tape_sequence, output.tape_step) == (NO_TAPE, NO_TAPE)


def test_steps_follow_robot_time() -> None:
    mux = CommandMux()
    rows = [[0.0, 0.1, 0.0], [0.0, 0.2, 0.0], [0.0, 0.3, 0.0]]
    assert mux.offer(tape(100_000, rows, sequence=7), now_us=100_000) is TapeOutcome.ACCEPTED
    for now_us, step in [(100_000, 0), (119_998, 0), (120_000, 1), (139_999, 1), (140_000, 2), (159_999, 2)]:
        output = mux.command(U, now_us)
        assert output.tape_playing and output.tape_step == step and output.tape_sequence == 7
        np.testing.assert_allclose(output.command_total, U + rows[step])


def test_late_tape_keeps_playing_until_it_runs_out_then_expires() -> None:
    mux = CommandMux()
    mux.offer(tape(0, [[0.0, 0.1, 0.0]] * 3), now_us=0)
    assert mux.command(U, 2 * STEP_US + 1000).tape_playing  # the next tape is late: keep playing
    expired = mux.command(U, 3 * STEP_US)
    assert not expired.tape_playing and expired.tape_expired
    np.testing.assert_array_equal(expired.command_total, U)
    assert mux.expirations == 1 and mux.current_tape is None
    assert mux.command(U, 4 * STEP_US).tape_expired  # stays expired until a new tape


def test_a_new_tape_replaces_the_old_and_clears_expiry() -> None:
    mux = CommandMux()
    mux.offer(tape(0, [[0.0, 0.1, 0.0]], sequence=1), now_us=0)
    mux.command(U, STEP_US)
    assert mux.offer(tape(STEP_US, [[0.0, -0.2, 0.0]], sequence=2), now_us=STEP_US) is TapeOutcome.ACCEPTED
    output = mux.command(U, STEP_US + 2000)
    assert output.tape_sequence == 2 and not output.tape_expired
    np.testing.assert_allclose(output.delta_u, [0.0, -0.2, 0.0])


def test_repeated_answer_is_a_duplicate_and_older_tapes_are_stale() -> None:
    mux = CommandMux()
    newer = tape(40_000, [[0.0, 0.1, 0.0]] * 2, sequence=5)
    assert mux.offer(newer, now_us=40_000) is TapeOutcome.ACCEPTED
    assert mux.offer(newer, now_us=42_000) is TapeOutcome.DUPLICATE
    assert mux.offer(tape(20_000, [[0.0, 0.2, 0.0]], sequence=4), now_us=42_000) is TapeOutcome.STALE
    assert mux.current_tape is newer
    assert mux.rejection_counts() == {"stale": 1}


@pytest.mark.parametrize("bad, outcome", [
    (tape(0, [[0.0, float("nan"), 0.0]]), TapeOutcome.NON_FINITE),
    (tape(0, [[0.0, float("inf"), 0.0]]), TapeOutcome.NON_FINITE),
    (tape(0, [[0.0, 0.61, 0.0]]), TapeOutcome.BEYOND_LIMIT),
    (tape(0, [[0.0, 1e6, 0.0]]), TapeOutcome.BEYOND_LIMIT),
    (tape(0, [[-1.5, 0.0, 0.0]]), TapeOutcome.BEYOND_LIMIT),
    (tape(0, [[0.0, 0.0, 0.0]] * 201), TapeOutcome.TOO_MANY_STEPS),
    (tape(0, [[0.0, 0.0, 0.0]], step_s=0.0), TapeOutcome.BAD_STEP),
    (tape(0, [[0.0, 0.0, 0.0]], step_s=float("nan")), TapeOutcome.BAD_STEP),
    (CommandTape(1, 0, 0, 0.02, np.zeros((2, 2))), TapeOutcome.BAD_SHAPE),
])
def test_bad_tapes_are_rejected_counted_and_flagged(bad: CommandTape, outcome: TapeOutcome) -> None:
    mux = CommandMux()
    good = tape(0, [[0.0, 0.1, 0.0]] * 5, sequence=1)
    mux.offer(good, now_us=0)
    assert mux.offer(bad, now_us=2000) is outcome
    assert mux.outcomes[outcome] == 1 and mux.current_tape is good
    output = mux.command(U, 4000)
    assert output.tape_rejected and output.tape_playing  # the good tape keeps playing
    mux.offer(tape(20_000, [[0.0, 0.0, 0.0]], sequence=2), now_us=20_000)
    assert not mux.command(U, 20_000).tape_rejected  # cleared by the next good tape


def test_tape_from_the_future_is_rejected() -> None:
    mux = CommandMux()
    assert mux.offer(tape(100_000, [[0.0, 0.0, 0.0]]), now_us=50_000) is TapeOutcome.FROM_FUTURE
    assert mux.current_tape is None


def test_limit_is_configurable_and_checked() -> None:
    mux = CommandMux(CommandMuxConfig(max_delta_u=(0.1, 0.1, 0.1)))
    assert mux.offer(tape(0, [[0.0, 0.2, 0.0]]), now_us=0) is TapeOutcome.BEYOND_LIMIT
    with pytest.raises(ValueError, match="max_delta_u"):
        CommandMux(CommandMuxConfig(max_delta_u=(0.1, -0.1, 0.1)))


def test_empty_tape_is_accepted_and_expires_at_once() -> None:
    mux = CommandMux()
    mux.offer(tape(0, [[0.0, 0.1, 0.0]]), now_us=0)
    assert mux.offer(CommandTape(2, 1, 2000, 0.02, np.zeros((0, 3))), now_us=2000) is TapeOutcome.ACCEPTED
    output = mux.command(U, 2000)
    assert output.tape_expired and not output.tape_playing
