"""The terminal spy: statistics on synthetic arrivals (window and whole-run rates, self-test channels hidden), and
a short live run as a subprocess."""

from __future__ import annotations

import math
import os
import pathlib
import subprocess
import sys
import threading
import time

import lcm
import pytest

from lcm_process_support import private_url, require_multicast
from lcm_types.cheetah_lcm import robot_state_t
from tools.operate import lcm_spy_java, spy
from common.lcm_url import SELF_TEST_CHANNEL_PREFIX

REPO_ROOT = pathlib.Path(spy.__file__).resolve().parents[2]
PUBLISH_PERIOD_S = 0.01
SPY_DURATION_S = 3.0
STOPPED_AFTER_S = 0.8  # the second channel goes quiet this long after the spy starts
SPY_WINDOW_S = 1.0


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


def test_whole_run_rate_outlives_the_window() -> None:
    stats = spy.ChannelStats(window_s=1.0)
    for tick in range(1000):  # 500 Hz for 2 s, then silence
        stats.record(tick * 0.002, b"12345678")
    summary = stats.summarize("adapter_state", 10.0)
    assert summary.rate_hz == 0.0 and summary.count == 1000
    assert summary.run_rate_hz == pytest.approx(500.0)
    assert "run_Hz" in spy.format_table([summary]).splitlines()[0]


def test_self_test_channels_are_hidden() -> None:
    monitor = spy.SpyMonitor()
    monitor.record(f"{SELF_TEST_CHANNEL_PREFIX}123_abcd", 0.0, b"token")
    monitor.record("adapter_state", 0.0, robot_state_t().encode())
    assert [s.channel for s in monitor.summaries(0.0)] == ["adapter_state"] and monitor.self_test_messages == 1


def test_show_decodes_latest_message() -> None:
    monitor = spy.SpyMonitor()
    state = robot_state_t()
    state.sequence = 42
    monitor.record("adapter_state", 0.0, state.encode())
    text = spy.render(monitor, 0.0, "adapter_state")
    assert "adapter_state (robot_state_t):" in text and "sequence = 42" in text
    assert "nothing received" in spy.render(monitor, 0.0, "elsewhere")


def _publish_until(url: str, stop: threading.Event, live: str, stopping: str) -> None:
    """Publish robot_state_t at about 100 Hz on ``live`` until ``stop``, and on ``stopping`` for a while."""
    lcm_handle = lcm.LCM(url)
    state = robot_state_t()
    lcm_handle.publish(f"{SELF_TEST_CHANNEL_PREFIX}{os.getpid()}", b"self-test token")
    stopping_until = time.monotonic() + STOPPED_AFTER_S
    while not stop.wait(PUBLISH_PERIOD_S):
        state.sequence += 1
        lcm_handle.publish(live, state.encode())
        if time.monotonic() < stopping_until:
            lcm_handle.publish(stopping, state.encode())


def _row(final: str, channel: str) -> list[str]:
    return next(line.split() for line in final.splitlines() if line.startswith(channel + " "))


def test_spy_subprocess_sees_live_channel_and_whole_run_rates() -> None:
    url = private_url()
    require_multicast(url)
    live, stopping = f"spy_live_{os.getpid()}", f"spy_stopping_{os.getpid()}"
    stop = threading.Event()
    spy_process = subprocess.Popen(
        [sys.executable, "-m", "tools.operate.spy", "--lcm-url", url, "--duration", str(SPY_DURATION_S), "--refresh", "60",
         "--window", str(SPY_WINDOW_S), "--show", live],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)  # the spy subscribes after its self-test
    publisher = threading.Thread(target=_publish_until, args=(url, stop, live, stopping), daemon=True)
    publisher.start()
    try:
        stdout, stderr = spy_process.communicate(timeout=30)
    finally:
        stop.set()
        publisher.join(timeout=5)
        if spy_process.poll() is None:
            spy_process.kill()
    assert spy_process.returncode == 0, stderr
    final = stdout.split("final,", 1)[1]
    assert final.splitlines()[1].split()[3:5] == ["win_Hz", "run_Hz"]
    live_row, stopped_row = _row(final, live), _row(final, stopping)
    assert live_row[1] == "robot_state_t" and int(live_row[2]) > 0 and float(live_row[3]) > 0.0
    assert int(stopped_row[2]) > 10 and float(stopped_row[3]) == 0.0  # quiet for longer than the window
    assert 20.0 < float(stopped_row[4]) < 200.0  # ... but it ran at about 100 Hz
    assert f"{live} (robot_state_t):" in final
    assert SELF_TEST_CHANNEL_PREFIX not in final


def test_java_spy_without_a_display_points_to_xvfb() -> None:
    environment = {key: value for key, value in os.environ.items() if key not in lcm_spy_java.DISPLAY_VARIABLES}
    result = subprocess.run([sys.executable, "-m", "tools.operate.lcm_spy_java", "--lcm-url", "memq://"], cwd=REPO_ROOT,
                            env=environment, capture_output=True, text=True, timeout=30)
    assert result.returncode == lcm_spy_java.EXIT_NO_DISPLAY
    assert result.stderr.strip().splitlines() == [lcm_spy_java.NO_DISPLAY] and "xvfb-run" in result.stderr
    assert lcm_spy_java.has_display({"DISPLAY": ":99"}) and not lcm_spy_java.has_display({})
