"""The event scripts of the bridge comparison (tests/bridge_events.py), played by the Python robot loop
(tests/bridge_player.py), reach every outcome and bad kind they are meant to reach; tests/test_bridge.py
plays the same scripts through the C++ bridge.
"""

from __future__ import annotations

import numpy as np

from bridge_events import random_events, scripted_events
from bridge_player import play_in_python
from lcm_types.cheetah_lcm import robot_state_t
from robot_sim.command_mux import TapeOutcome


# ---- the scripts reach what they are meant to ---------------------------------------------

def _results(lines: list[str], kind: str) -> set[str]:
    return {line.split()[1] for line in lines if line.startswith(kind + " ")}


def test_the_scripted_events_reach_every_outcome_and_bad_kind() -> None:
    lines = play_in_python(scripted_events().text())
    tape_results = _results(lines, "tape")
    # From bytes, a non-finite tape is dropped by the decoder (bad_non_finite) before the mux sees
    # it, and a decoded tape always has 3 columns: NON_FINITE and BAD_SHAPE are unit-tested instead.
    expected_outcomes = {outcome.value for outcome in TapeOutcome} - {TapeOutcome.BAD_SHAPE.value,
                                                                      TapeOutcome.NON_FINITE.value}
    assert expected_outcomes <= tape_results, expected_outcomes - tape_results
    bad_kinds = {"bad_too_short", "bad_truncated", "bad_trailing_bytes", "bad_bad_length", "bad_unknown_type",
                 "bad_wrong_type", "bad_non_finite"}
    assert bad_kinds <= tape_results, bad_kinds - tape_results
    assert {"ignored_fallback", "ignored_estop", "ignored_operator_timeout"} <= tape_results
    assert _results(lines, "operator") == {"ok", "bad_truncated", "bad_non_finite"}
    statuses = {int(line.split()[10]) for line in lines if line.startswith("tick ")}
    assert statuses == {robot_state_t.STATUS_OK, robot_state_t.STATUS_STANDING_UP, robot_state_t.STATUS_FALLEN,
                        robot_state_t.STATUS_ESTOP, robot_state_t.STATUS_SAFETY_FALLBACK,
                        robot_state_t.STATUS_OPERATOR_TIMEOUT}
    flags = 0
    for line in lines:
        if line.startswith("tick "):
            flags |= int(line.split()[11])
    assert flags == (robot_state_t.FLAG_TAPE_PLAYING | robot_state_t.FLAG_TAPE_EXPIRED
                     | robot_state_t.FLAG_TAPE_REJECTED | robot_state_t.FLAG_DEADLINE_OVERRUN)


def test_a_late_tape_plays_from_the_step_robot_time_has_reached() -> None:
    lines = [line.split() for line in play_in_python(scripted_events().text()) if line.startswith("tick ")]
    # tape 2 answers tick 10 (20 ms) and arrives after tick 24 (48 ms): tick 25 (50 ms) plays its step 1
    assert (lines[25][8], lines[25][9]) == ("2", "1")


def test_a_silent_operator_ramps_the_command_to_zero_and_a_fresh_command_resumes() -> None:
    """The scripted silence: 0.5 s of robot time after the last command the watchdog trips, the
    command [0.3, 0.5, -0.2] falls at 4 rad/s^2 and 2 m/s^2 to zero, tapes are ignored, and a roll
    spike under it shows the watchdog's status; the next command runs at once."""
    ticks = [line.split() for line in play_in_python(scripted_events().text()) if line.startswith("tick ")]
    status = [int(fields[10]) for fields in ticks]
    tripped = [index for index, value in enumerate(status) if value == robot_state_t.STATUS_OPERATOR_TIMEOUT]
    first, last = tripped[0], tripped[-1]
    assert len(tripped) == last - first + 1  # one silence, ticks in a row
    assert status[first - 1] == robot_state_t.STATUS_OK and status[last + 1] == robot_state_t.STATUS_SAFETY_FALLBACK
    before = [float(value) for value in ticks[first - 1][2:5]]
    assert before[0] == 0.3 and before[2] == -0.2 and float(ticks[first - 1][6]) > 0.0  # u + a playing tape
    command = np.array([[float(value) for value in fields[2:5]] for fields in ticks[first:last + 1]])
    assert ticks[first][8] == "-1"  # the tape is dropped on the tick that trips
    np.testing.assert_allclose(command[1], [0.3 - 4.0 * 0.002, 0.5 - 2.0 * 0.002, -0.2 + 2.0 * 0.002], atol=1e-12)
    assert np.all(np.abs(command[125:]) == 0.0)  # 0.5 m/s at 2 m/s^2: 0.25 s, 125 ticks
    assert np.all(np.diff(np.abs(command), axis=0) <= 0.0)
    assert [float(value) for value in ticks[last + 1][2:5]] == [0.0, 0.4, 0.0]


def test_the_random_events_play_tapes_and_fall_back() -> None:
    lines = play_in_python(random_events(seed=0).text())
    tape_results = [line.split()[1] for line in lines if line.startswith("tape ")]
    assert tape_results.count("accepted") > 30 and "duplicate" in tape_results and "stale" in tape_results
    assert "ignored_fallback" in tape_results and "beyond_limit" in tape_results
    assert "ignored_operator_timeout" in tape_results
    playing = sum(1 for line in lines if line.startswith("tick ") and int(line.split()[11]) & robot_state_t.FLAG_TAPE_PLAYING)
    assert playing > 300
