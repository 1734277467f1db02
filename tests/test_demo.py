"""The demo's summary: post-kick error as tools.pipeline.impulse_protocol.kick_response defines it, on synthetic runs."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from tools.paper import demo
from tools.pipeline.impulse_protocol import KICK_TIMES_S, RESPONSE_WINDOW_S
from tools.operate.trajectory import Trajectory

SAMPLE_S = 0.01


def _run(error_after_kick_mps: float, duration_s: float = 24.0) -> dict[str, np.ndarray]:
    """A run commanding v_y = 0.1 whose true v_y is off by ``error`` in each kick window and exact elsewhere."""
    t = np.arange(round(duration_s / SAMPLE_S)) * SAMPLE_S
    in_window = np.zeros(t.size, dtype=bool)
    for kick in KICK_TIMES_S:
        in_window |= (t >= kick) & (t < kick + RESPONSE_WINDOW_S)
    command = np.full(t.size, 0.1)
    return {"time_s": t, "u_vy": command, "true_vy": command - np.where(in_window, error_after_kick_mps, 0.0)}


def test_summary_gives_both_errors_and_the_cut():
    summary = demo.summarise(_run(0.2), _run(0.05))
    assert summary["post_kick_error_without"] == pytest.approx(0.2)
    assert summary["post_kick_error_with"] == pytest.approx(0.05)
    assert summary["reduction_pct"] == pytest.approx(75.0)
    assert summary["kicks_scored"] == len(KICK_TIMES_S)


def test_summary_lines_end_with_the_json_the_issue_asks_for():
    lines = demo.summary_lines(demo.summarise(_run(0.2), _run(0.15)))
    assert len(lines) == 3
    assert "0.2000" in lines[0] and "0.1500" in lines[0]
    assert "25.0 %" in lines[1]
    parsed = json.loads(lines[2])
    assert set(parsed) == {"post_kick_error_without", "post_kick_error_with", "reduction_pct"}
    assert parsed["reduction_pct"] == pytest.approx(25.0)


def test_a_worse_run_with_adaptation_shows_a_negative_cut():
    assert demo.summarise(_run(0.1), _run(0.2))["reduction_pct"] == pytest.approx(-100.0)


def test_summary_refuses_runs_that_end_before_the_first_kick_window():
    with pytest.raises(ValueError, match="no kick window"):
        demo.summarise(_run(0.2, duration_s=4.0), _run(0.1, duration_s=4.0))


def test_scoring_arrays_take_the_operator_lateral_command():
    n = 4
    command = np.array([[0.0, 1.0, 0.3]] * n)
    trajectory = Trajectory(np.arange(n) * 0.002, np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 4, 3)), command)
    arrays = demo.scoring_arrays(trajectory, np.full(n, 0.25))
    np.testing.assert_allclose(arrays["u_vy"], 0.3)
    np.testing.assert_allclose(arrays["true_vy"], 0.25)


def test_plot_is_written(tmp_path: pathlib.Path):
    runs = {"without": _run(0.2), "with": _run(0.05)}
    demo.plot(runs, {"without": "without", "with": "with"}, tmp_path / "demo.png")
    assert (tmp_path / "demo.png").stat().st_size > 10_000


def test_demo_refuses_a_run_too_short_for_a_kick(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as raised:
        demo.main(["--duration", "5"])
    assert raised.value.code == 2
    assert "before the first kick" in capsys.readouterr().err


def test_coverage_line_says_when_ticks_are_missing():
    assert demo.coverage_line(12000, 24.0) == "12000 of 12000 ground-truth ticks logged"
    assert "left out of the scores" in demo.coverage_line(11902, 24.0)
