"""The adapter LCM bench (lockstep and round trip with mpc+finetune, start to first tape) runs and reports its figures."""

from __future__ import annotations

import json
import subprocess

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, require_multicast
from tools.operate.process_group import python_module

KEYS = ("lockstep_realtime_factor_mpc", "lockstep_realtime_factor_mpc_old_tick", "lcm_roundtrip_ms_p50_mpc",
        "adapter_first_tape_s")


def test_adapter_lcm_bench_reports_every_figure() -> None:
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.bench_adapter_lcm", "--runs", "1", "--lockstep-s", "0.6",
                                          "--realtime-s", "0.6", "--starts", "1"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    assert all(figures[key] is not None and figures[key] > 0.0 for key in KEYS), figures
    assert figures["lockstep_misses_mpc"] == 0 and figures["lockstep_runs_mpc"] == 1
    assert figures["adapter_starts"] == 1


def test_the_lockstep_comparison_with_another_checkout_reports_both_sides() -> None:
    """Against itself (the same checkout as the base): both sides' figures, their ratio, no misses."""
    require_multicast(private_url())
    result = subprocess.run(python_module("tools.bench.bench_adapter_lcm", "--against-root", str(REPO_ROOT), "--runs",
                                          "1", "--lockstep-s", "0.6", "--realtime-s", "0.6"),
                            cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    figures = json.loads(result.stdout)
    for key in ("lockstep_realtime_factor_mpc", "lcm_roundtrip_ms_p50_mpc"):
        assert figures[key] > 0.0 and figures[f"{key}_base"] > 0.0, figures
    assert figures["lockstep_speedup_mpc_over_base"] > 0.0
    assert figures["lockstep_misses_mpc"] == figures["lockstep_misses_mpc_base"] == 0
