"""The terminal spy: statistics on synthetic arrivals, and a short live run as a subprocess."""

from __future__ import annotations

import math
import os
import pathlib
import subprocess
import sys
import threading

import lcm
import pytest

from lcm_types.cheetah_lcm import robot_state_t
from tools import spy
from common.lcm_url import multicast_self_test

REPO_ROOT = pathlib.Path(spy.__file__).resolve().parent.parent
LOCAL_URL = "udpm://239.255.76.67:7667?ttl=0"
PUBLISH_PERIOD_S = 0.01
SPY_DURATION_S = 2.0


def test_statistics_of_a_steady_stream() -> None:
    stats = spy.ChannelStats(window_s=1.0)
    message = robot_state_t().encode()
    for tick in range(300):
        stats.record(tick * PUBLISH_PERIOD_S, message)
    summary = stats.summarize("adapter_state", 299 * PUBLISH_PERIOD_S)
    assert summary.type_name == "robot_state_t" and summary.count == 300
    assert summary.rate_hz == pytest.approx(100.0)
    assert summary.interval_std_ms == pytest.approx(0.0, abs=1e-6)
    assert summary.interval_p99_ms == pytest.approx(10.0)
    assert summary.kilobytes_per_s == pytest.approx(100.0 * len(message) / 1000.0)


def test_silent_channel_decays_to_zero_rate() -> None:
    stats = spy.ChannelStats(window_s=1.0)
    stats.record(0.0, b"12345678")
    stats.record(0.1, b"12345678")
    summary = stats.summarize("x", 5.0)
    assert summary.rate_hz == 0.0 and math.isnan(summary.interval_std_ms)
    assert summary.type_name == "?" + b"12345678".hex()


def test_show_decodes_latest_message() -> None:
    monitor = spy.SpyMonitor()
    state = robot_state_t()
    state.sequence = 42
    monitor.record("adapter_state", 0.0, state.encode())
    text = spy.render(monitor, 0.0, "adapter_state")
    assert "adapter_state (robot_state_t):" in text and "sequence = 42" in text
    assert "nothing received" in spy.render(monitor, 0.0, "elsewhere")


def _publish_until(stop: threading.Event, channel: str) -> None:
    """Publish robot_state_t on ``channel`` at about 100 Hz until ``stop`` is set."""
    lcm_handle = lcm.LCM(LOCAL_URL)
    state = robot_state_t()
    while not stop.wait(PUBLISH_PERIOD_S):
        state.sequence += 1
        lcm_handle.publish(channel, state.encode())


def test_spy_subprocess_sees_live_channel() -> None:
    ok, message = multicast_self_test(LOCAL_URL)
    if not ok:
        pytest.skip(f"UDP multicast does not work on this host: {message}")
    channel = f"spy_test_{os.getpid()}"
    stop = threading.Event()
    publisher = threading.Thread(target=_publish_until, args=(stop, channel), daemon=True)
    publisher.start()
    try:
        result = subprocess.run(
            [sys.executable, "-m", "tools.spy", "--lcm-url", LOCAL_URL, "--duration", str(SPY_DURATION_S),
             "--refresh", "60", "--show", channel],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=30,
        )
    finally:
        stop.set()
        publisher.join(timeout=5)
    assert result.returncode == 0, result.stderr
    final = result.stdout.split("final,", 1)[1]
    row = next(line.split() for line in final.splitlines() if line.startswith(channel + " "))
    assert row[1] == "robot_state_t"
    assert int(row[2]) > 0 and float(row[3]) > 0.0
    assert f"{channel} (robot_state_t):" in final
