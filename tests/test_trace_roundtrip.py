"""The round-trip trace: stage arithmetic on known stamps, and a brief real run as a subprocess."""

from __future__ import annotations

import json
import math
import subprocess

import pytest

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, require_multicast
from tools.operate.process_group import python_module
from tools.bench.trace_roundtrip import STAGES, stage_times_ms


def test_stages_are_differences_of_the_stamps_of_answered_states_only() -> None:
    names = sorted({name for _, start, end in STAGES for name in (start, end)})
    stamps = {name: {"10": 1.0 + 0.001 * index, "20": 2.0 + 0.002 * index} for index, name in enumerate(names)}
    del stamps["robot_tape_handler"]["20"]  # state 20 got no answer: left out of every stage
    stamps["robot_wait_start"] = {"10": 5.0}  # its wait began after the tape came: still in its tick
    times = stage_times_ms(stamps)
    index = {name: position for position, name in enumerate(names)}
    for stage, start, end in STAGES:
        assert times[stage] == pytest.approx([index[end] - index[start]]), stage
    assert times["robot still in its tick when the tape came (count)"] == [1.0]


def test_a_brief_traced_run_reports_every_stage() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.trace_roundtrip", "--duration", "1", "--repeats", "1"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout.splitlines()[-1])["default"]
    # a wire stage can be negative: the receiver may run before the sender's publish call returns
    assert all(math.isfinite(figures[stage]) for stage, _, _ in STAGES), figures
    assert figures["total (publish start to handler)"] > 0.0 and figures["answer to tape publish"] > 0.0
    assert figures["run roundtrip_ms_p50 (median of runs)"] > 0.0 and figures["runs"] == 1
