"""The LCM benchmark runs briefly as a subprocess and reports every figure (values are not asserted:
timings on a shared VM are not test material)."""

from __future__ import annotations

import json
import subprocess

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, require_multicast
from tools.process_group import python_module

KEYS = ("lcm_roundtrip_ms_p50", "lcm_roundtrip_ms_p99", "adapter_period_jitter_ms_p99", "lockstep_realtime_factor")


def test_bench_reports_every_figure() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench_lcm", "--realtime-s", "0.6", "--lockstep-s", "0.4"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert all(figures[key] is not None and figures[key] >= 0.0 for key in KEYS), figures
    assert figures["lockstep_misses"] == 0


def test_link_bench_reports_the_added_latency() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench_link", "--count", "40"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert figures["link_pingpong_relayed_ms_p50"] > 0.0 and "link_emulator_added_latency_ms_p50" in figures
