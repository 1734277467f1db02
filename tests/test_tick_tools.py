"""The tick's comparison tools: tape_check finds this checkout equal to itself and flags a changed tape;
tick_compare renders a split table and refuses a folder that is no checkout."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest

from tools.bench import tape_check, tick_compare

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_tape_check_finds_this_checkout_equal_to_itself():
    out = subprocess.run([sys.executable, "-m", "tools.bench.tape_check", "--against", str(ROOT), "--run-s", "1.0"],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "equal to the bit" in out.stdout


def test_tape_check_reports_a_tape_that_differs():
    kept = tape_check.record_in(ROOT, 1.0, None)
    observation, tape, offset, status, source = kept[-1]
    kept[-1] = (observation, tape + np.where(tape == 0.0, 1e-12, tape * 1e-15), offset, status, source)
    differences = tape_check.replay(kept, None)
    assert len(differences) == 1 and differences[0].startswith(f"tick {len(kept) - 1}:")


def test_tick_compare_renders_the_parts_of_both_checkouts():
    table = tick_compare.render({"against": {"harm_guard": 0.36, "tick": 0.9},
                                 "this": {"harm_guard": 0.05, "mlp_step": 0.12, "tick": 0.38}}, "old")
    lines = table.splitlines()
    assert lines[0] == "| part | old | this checkout | ratio |"
    assert "| harm_guard | 0.360 | 0.050 | 7.2x |" in lines and "| mlp_step | - | 0.120 | - |" in lines
    assert lines[-1] == "| tick | 0.900 | 0.380 | 2.4x |"


def test_tick_compare_refuses_a_folder_that_is_no_checkout(tmp_path):
    with pytest.raises(SystemExit, match="not a checkout"):
        tick_compare.main(["--against", str(tmp_path), "--rounds", "1"])
