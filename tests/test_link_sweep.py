"""The link sweep's scoring, table and heat map on synthetic data, and its command line on the committed result."""

from __future__ import annotations

import json
import pathlib
import subprocess

import numpy as np

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT
from tools.faults.link_sweep import plot, post_kick_error, table
from tools.operate.process_group import python_module


def _result() -> dict:
    cells = [{"loss_percent": loss, "delay_ms": delay, "post_kick_error_mps": 0.05 + loss / 1000, "fell": False}
             for loss in (0.0, 10.0) for delay in (0.0, 40.0)]
    return {"policy": "mpc", "mode": "realtime", "passthrough": {"post_kick_error_mps": 0.1}, "cells": cells}


def test_post_kick_error_is_the_mean_over_each_covered_window() -> None:
    t = np.arange(0.0, 12.0, 0.002)
    arrays = {"time_s": t, "u_vy": np.zeros_like(t), "true_vy": np.where((t >= 5.0) & (t < 7.0), 0.3, 0.0)}
    assert np.allclose(post_kick_error(arrays), [0.3, 0.0])  # kicks at 5 and 10 s covered, 15 and 20 s not


def test_table_and_heat_map(tmp_path: pathlib.Path) -> None:
    text = table(_result())
    assert "| 10 % | 0.0600 (0.60) | 0.0600 (0.60) |" in text
    plot(_result(), tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").stat().st_size > 1000


def test_command_line_prints_the_committed_table() -> None:
    committed = REPO_ROOT / "results" / "link_sweep.json"
    result = subprocess.run(python_module("tools.faults.link_sweep", "--table-from", str(committed)), cwd=REPO_ROOT,
                            env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
    sweep = json.loads(committed.read_text())
    assert "passthrough" in result.stdout
    grid = {(cell["loss_percent"], cell["delay_ms"]) for cell in sweep["cells"]}
    losses, delays = {loss for loss, _ in grid}, {delay for _, delay in grid}
    assert len(sweep["cells"]) == len(grid) == len(losses) * len(delays)  # each cell of its grid, once
