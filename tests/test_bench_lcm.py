"""The LCM benchmark runs briefly as a subprocess and reports every figure (values are not asserted:
timings on a shared VM are not test material)."""

from __future__ import annotations

import json
import subprocess

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, require_multicast
from tools.bench.bench_lcm import realtime_refusal
from tools.operate.process_group import python_module

KEYS = ("lcm_roundtrip_ms_p50", "lcm_roundtrip_ms_p99", "adapter_period_jitter_ms_p99", "lockstep_realtime_factor")
REALTIME_KEYS = ("lcm_roundtrip_ms_p50", "realtime_overruns_per_s", "realtime_overruns_per_s_floor",
                 "lockstep_realtime_factor")


def test_bench_reports_every_figure() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.bench_lcm", "--realtime-s", "0.6", "--lockstep-s", "0.4",
                                          "--lockstep-repeats", "2"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert all(figures[key] is not None and figures[key] >= 0.0 for key in KEYS), figures
    assert figures["lockstep_misses"] == 0
    assert figures["lockstep_runs"] == 2  # the figure is the median of that many runs
    if realtime_refusal() is None:  # both schedulings ran, interleaved; the headline is the SCHED_FIFO one
        assert figures["realtime_scheduling"].startswith("SCHED_FIFO robot 50 on CPU 1, adapter 40 on CPU 0")
        assert all(figures[f"{key}_without_rt"] >= 0.0 for key in REALTIME_KEYS), figures
        assert figures["lockstep_misses_without_rt"] == 0
    else:
        assert "refused" in figures["realtime_scheduling"]
    assert all(figures[key] >= 0.0 for key in REALTIME_KEYS), figures


def test_bench_without_rt_runs_the_ordinary_scheduler_only() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.bench_lcm", "--realtime-s", "0.4", "--lockstep-s", "0.2",
                                          "--lockstep-repeats", "1", "--no-rt"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert figures["realtime_scheduling"] == "ordinary scheduler; real-time scheduling not asked for (--no-rt)"
    assert not [key for key in figures if key.endswith("_without_rt")] and figures["lcm_roundtrip_ms_p50"] > 0.0


def test_link_bench_reports_the_added_latency() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.bench_link", "--count", "40"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert figures["link_pingpong_relayed_ms_p50"] > 0.0 and "link_emulator_added_latency_ms_p50" in figures
