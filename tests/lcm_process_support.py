"""Shared pieces of the multi-process LCM tests: a private ttl=0 URL, argv builders, a state watcher.

Every test gets its own multicast port, so parallel runs (and other engineers' tests) on this host
never see each other's traffic; the TTL is always 0, so nothing leaves the host.
"""

from __future__ import annotations

import os
import pathlib
import threading
import time
from dataclasses import dataclass

import lcm
import numpy as np
import pytest

from lcm_types import channels, wire
from lcm_types.cheetah_lcm import robot_state_t
from lcm_types.receiving import handle_pending
from common.lcm_url import multicast_self_test, private_udpm_url
from tools.operate.process_group import ProcessGroup, python_module
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
MULTICAST_GROUP = "239.255.76.67"
SHORT_TIMELINE = str(REPO_ROOT / "config" / "timelines" / "short_walk.yaml")
TEST_ENVIRONMENT = {**os.environ, **SINGLE_THREAD_ENVIRONMENT}


def private_url() -> str:
    """A udpm URL with ttl=0 on a port of its own."""
    return private_udpm_url()


def require_multicast(url: str) -> None:
    """Skip the test, with the fix, when UDP multicast does not come back on this host."""
    ok, message = multicast_self_test(url, timeout_s=2.0)
    if not ok:
        pytest.skip(f"UDP multicast does not work on this host: {message}")


def process_group() -> ProcessGroup:
    """Children in the repository root with single-threaded numerics (stopped by ``with``)."""
    return ProcessGroup(cwd=REPO_ROOT, env=TEST_ENVIRONMENT)


def robot_argv(url: str, mode: str, duration_s: float, *extra: str) -> list[str]:
    """The robot process."""
    return python_module("robot_sim.robot_process", "--lcm-url", url, "--mode", mode, "--duration", str(duration_s),
                         *extra)


def adapter_argv(url: str, *extra: str) -> list[str]:
    """The adapter process with the passthrough policy."""
    return python_module("adapter.adapter_process", "--lcm-url", url, "--policy", "passthrough", *extra)


def timeline_argv(url: str, timeline: str = SHORT_TIMELINE) -> list[str]:
    """The operator timeline publisher."""
    return python_module("tools.operate.operator_timeline", "--lcm-url", url, "--timeline", timeline)


def link_argv(robot_url: str, adapter_url: str, config: str | None = None, *extra: str) -> list[str]:
    """The link emulator between a robot-side and an adapter-side URL."""
    return python_module("tools.operate.link_emulator", "--robot-url", robot_url, "--adapter-url", adapter_url,
                         *(["--config", config] if config else []), *extra)


def flood(url: str, channel_names: tuple[str, ...], rate_hz: float, duration_s: float, seed: int = 0) -> int:
    """Publish random garbage (8 to 400 bytes) at ``rate_hz``, cycling over the channels; returns the count.

    Paced on monotonic deadlines with sleeps, not a busy loop; meant for a background thread."""
    handle = lcm.LCM(url)
    random = np.random.default_rng(seed)
    period_s, start = 1.0 / rate_hz, time.monotonic()
    sent = 0
    while sent < round(rate_hz * duration_s):
        handle.publish(channel_names[sent % len(channel_names)], random.bytes(int(random.integers(8, 400))))
        sent += 1
        time.sleep(max(0.0, start + sent * period_s - time.monotonic()))
    return sent


@dataclass(frozen=True)
class SeenState:
    """The parts of a robot_state_t the tests look at."""

    utime: int
    sequence: int
    flags: int
    status: int
    velocity_body_x: float
    command_operator: tuple[float, ...]
    command_total: tuple[float, ...]
    tape_sequence: int = -1
    tape_step: int = -1


class StateWatcher:
    """Records every robot state on a URL from a background thread."""

    def __init__(self, url: str):
        self.states: list[SeenState] = []
        self._lcm = lcm.LCM(url)
        self._lcm.subscribe(channels.ADAPTER_STATE, self._record)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="state-watcher", daemon=True)
        self._thread.start()

    def _record(self, _channel: str, data: bytes) -> None:
        message, _ = wire.decode_or_none(robot_state_t, data)
        if message is None:
            return  # the bad-input test publishes garbage here on purpose
        self.states.append(SeenState(message.utime, message.sequence, message.flags, message.status,
                                     message.vBody[0], tuple(message.command_operator),
                                     tuple(message.command_total), message.tape_sequence, message.tape_step))

    def _serve(self) -> None:
        while not self._stop.is_set():
            handle_pending(self._lcm, 0.05)

    @property
    def latest_time_s(self) -> float:
        """Robot time of the newest state seen, -1 before any."""
        return self.states[-1].utime * 1e-6 if self.states else -1.0

    def publish(self, channel: str, data: bytes) -> None:
        """Publish raw bytes on the watcher's URL."""
        self._lcm.publish(channel, data)

    def close(self) -> None:
        """Stop the background thread."""
        self._stop.set()
        self._thread.join(timeout=2.0)
