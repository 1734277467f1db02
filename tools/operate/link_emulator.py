"""Link emulator: relays LCM between a robot-side URL and an adapter-side URL with seeded faults.

    python -m tools.operate.link_emulator --robot-url udpm://239.255.76.67:7667?ttl=0 \
        --adapter-url udpm://239.255.76.67:7668?ttl=0 [--config config/link_faults/loss20.yaml] [--seed N]

Every channel heard on one side is published on the other, after the faults of
``tools.operate.link_faults`` for that direction and channel: drop, fixed delay, jitter, hold-back
(reordering) and duplication. Release times sit in a heap; the loop waits in ``select`` on both
LCM sockets until the next release (no busy loop). A udpm socket also hears what this process
publishes on it, so each side remembers the bytes it published and ignores them once when they
come back. At SIGINT/SIGTERM it prints per direction and channel what it did, as a JSON line that
``parse_summary`` reads. Both URLs must stay on this host (ttl=0, or memq:// in one process).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import heapq
import itertools
import json
import select
import sys
import time
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import lcm

from lcm_types.receiving import handle_pending
from common.lcm_url import url_ttl
from tools.operate.link_faults import ADAPTER_TO_ROBOT, ROBOT_TO_ADAPTER, LinkFaults, load_link_faults
from common.link_profile import DEFAULT_RECEIVE_BUFFER_BYTES, with_receive_buffer
from common.stop_flag import StopFlag

SUMMARY_JSON_PREFIX = "link emulator summary json: "
READY_LINE = "link emulator: relaying"
IDLE_WAIT_S = 0.1  # longest wait when nothing is due, so stop requests are seen promptly
ECHO_MEMORY_S = 2.0  # own publications not heard back within this are forgotten
SKIPPED_CHANNEL_PREFIX = "LCM_SELF_TEST"  # each side's multicast self-test stays on its side
LATENESS_SAMPLES = 100_000  # newest release latenesses kept for the summary percentiles
COUNTERS = ("received", "relayed", "dropped", "delayed", "reordered", "duplicated", "held_back")


def adapter_side_url(robot_url: str) -> str:
    """The robot URL with its port one higher: the default adapter side of the emulator."""
    parsed = urllib.parse.urlparse(robot_url)
    if parsed.scheme != "udpm" or parsed.port is None:
        raise ValueError(f"cannot derive an adapter-side URL from {robot_url}; give one explicitly")
    return parsed._replace(netloc=f"{parsed.hostname}:{parsed.port + 1}").geturl()


def check_local(url: str) -> None:
    """ValueError unless ``url`` keeps traffic on this host (udpm with ttl=0, or memq)."""
    scheme = urllib.parse.urlparse(url).scheme
    if scheme == "memq":
        return
    if scheme != "udpm" or url_ttl(url) != 0:
        raise ValueError(f"the link emulator only relays on this host: {url} must be udpm with ttl=0")


class _OwnEcho:
    """What one side published, so its own copies heard back are not relayed again."""

    def __init__(self, clock: Callable[[], float]):
        self._clock = clock
        self._pending: collections.Counter[tuple[str, bytes]] = collections.Counter()
        self._order: collections.deque[tuple[float, tuple[str, bytes]]] = collections.deque()

    def published(self, channel: str, data: bytes) -> None:
        """Remember one publication."""
        key = (channel, data)
        self._pending[key] += 1
        self._order.append((self._clock(), key))

    def is_own(self, channel: str, data: bytes) -> bool:
        """Whether this message is one of ours coming back (consumes it)."""
        self._forget_old()
        key = (channel, data)
        if self._pending[key] <= 0:
            return False
        self._pending[key] -= 1
        return True

    def _forget_old(self) -> None:
        """Drop memories older than ECHO_MEMORY_S (their echo was lost)."""
        cutoff = self._clock() - ECHO_MEMORY_S
        while self._order and self._order[0][0] < cutoff:
            _, key = self._order.popleft()
            if self._pending[key] > 0:
                self._pending[key] -= 1
            if self._pending[key] <= 0:
                del self._pending[key]


@dataclass
class _Side:
    """One LCM endpoint of the emulator."""

    name: str
    handle: lcm.LCM
    echo: _OwnEcho
    direction_out: str  # the direction of what this side hears
    peer: "_Side | None" = None
    own_echoes: int = 0


@dataclass
class RelayCounts:
    """Counters per (direction, channel)."""

    counts: dict[tuple[str, str], collections.Counter] = field(default_factory=dict)

    def add(self, direction: str, channel: str, name: str, amount: int = 1) -> None:
        """Add to one counter."""
        self.counts.setdefault((direction, channel), collections.Counter())[name] += amount

    def nested(self) -> dict[str, dict[str, dict[str, int]]]:
        """``{direction: {channel: {counter: n}}}`` with every counter present."""
        result: dict[str, dict[str, dict[str, int]]] = {ROBOT_TO_ADAPTER: {}, ADAPTER_TO_ROBOT: {}}
        for (direction, channel), counter in sorted(self.counts.items()):
            result[direction][channel] = {name: int(counter[name]) for name in COUNTERS}
        return result


class LinkEmulator:
    """Relays every channel between two LCM handles through ``LinkFaults``."""

    def __init__(self, robot_handle: lcm.LCM, adapter_handle: lcm.LCM, faults: LinkFaults,
                 clock: Callable[[], float] = time.monotonic):
        self.faults, self._clock = faults, clock
        self.counts = RelayCounts()
        self.robot = _Side("robot", robot_handle, _OwnEcho(clock), ROBOT_TO_ADAPTER)
        self.adapter = _Side("adapter", adapter_handle, _OwnEcho(clock), ADAPTER_TO_ROBOT)
        self.robot.peer, self.adapter.peer = self.adapter, self.robot
        self._heap: list[tuple[float, int, _Side, str, bytes, int]] = []
        self._tiebreak = itertools.count()
        self._received_index: collections.Counter[tuple[str, str]] = collections.Counter()
        self._newest_released: dict[tuple[str, str], int] = {}
        self.release_lateness_s: collections.deque[float] = collections.deque(maxlen=LATENESS_SAMPLES)
        for side in (self.robot, self.adapter):
            side.handle.subscribe(".*", self._receiver(side))

    def _receiver(self, side: _Side) -> Callable[[str, bytes], None]:
        """The LCM handler of one side."""
        def receive(channel: str, data: bytes) -> None:
            if channel.startswith(SKIPPED_CHANNEL_PREFIX):
                return
            if side.echo.is_own(channel, data):
                side.own_echoes += 1
                return
            self._schedule(side, channel, bytes(data))
        return receive

    def _schedule(self, side: _Side, channel: str, data: bytes) -> None:
        """Decide the fate of one received message and queue its copies."""
        direction, key = side.direction_out, (side.direction_out, channel)
        now = self._clock()
        index = self._received_index[key]
        self._received_index[key] += 1
        fate = self.faults.fate(direction, channel)
        for delay_s in fate.delays_s:
            heapq.heappush(self._heap, (now + delay_s, next(self._tiebreak), side.peer, channel, data, index))
        counts = self.counts
        counts.add(direction, channel, "received")
        counts.add(direction, channel, "held_back", int(fate.held_back))
        counts.add(direction, channel, "duplicated", fate.copies - 1)
        counts.add(direction, channel, "dropped", fate.copies - len(fate.delays_s))
        counts.add(direction, channel, "delayed", sum(1 for delay_s in fate.delays_s if delay_s > 0.0))

    def release_due(self) -> int:
        """Publish every copy whose release time has come; returns how many."""
        released = 0
        while self._heap and self._heap[0][0] <= self._clock():
            due_s, _, target, channel, data, index = heapq.heappop(self._heap)
            self.release_lateness_s.append(self._clock() - due_s)
            direction = target.peer.direction_out
            key = (direction, channel)
            newest = self._newest_released.get(key, -1)
            if index < newest:
                self.counts.add(direction, channel, "reordered")
            self._newest_released[key] = max(newest, index)
            target.echo.published(channel, data)
            target.handle.publish(channel, data)
            self.counts.add(direction, channel, "relayed")
            released += 1
        return released

    def next_wait_s(self, longest_s: float = IDLE_WAIT_S) -> float:
        """Seconds until the next release (at most ``longest_s``)."""
        if not self._heap:
            return longest_s
        return min(longest_s, max(0.0, self._heap[0][0] - self._clock()))

    def serve_once(self, longest_wait_s: float = IDLE_WAIT_S) -> None:
        """Wait for a message or the next release, handle what came, publish what is due."""
        descriptors = {side.handle.fileno(): side for side in (self.robot, self.adapter)}
        ready, _, _ = select.select(list(descriptors), [], [], self.next_wait_s(longest_wait_s))
        for descriptor in ready:
            handle_pending(descriptors[descriptor].handle, 0.0)
        self.release_due()

    def run(self, stop: Callable[[], bool]) -> None:
        """Relay until ``stop()``."""
        while not stop():
            self.serve_once()

    def summary(self) -> dict[str, Any]:
        """What the emulator did, as JSON-able values."""
        lateness_ms = sorted(1000.0 * value for value in self.release_lateness_s)
        p50 = lateness_ms[len(lateness_ms) // 2] if lateness_ms else None
        p99 = lateness_ms[min(len(lateness_ms) - 1, int(0.99 * len(lateness_ms)))] if lateness_ms else None
        return {"counts": self.counts.nested(), "own_echoes_ignored": self.robot.own_echoes + self.adapter.own_echoes,
                "pending": len(self._heap), "release_lateness_ms_p50": p50, "release_lateness_ms_p99": p99,
                "seed": self.faults.config.seed, "config": self.faults.config.source}


def report(summary: dict[str, Any]) -> str:
    """Human lines per direction and channel, then the JSON line."""
    lines = [f"link emulator summary ({summary['config']}, seed {summary['seed']}):"]
    for direction, per_channel in summary["counts"].items():
        for channel, counts in per_channel.items():
            lines.append(f"  {direction} {channel}: " + ", ".join(f"{name} {counts[name]}" for name in COUNTERS))
    lines.append(SUMMARY_JSON_PREFIX + json.dumps(summary, sort_keys=True))
    return "\n".join(lines)


def parse_summary(text: str) -> dict[str, Any] | None:
    """The JSON summary in the emulator's output, or None."""
    for line in reversed(text.splitlines()):
        index = line.find(SUMMARY_JSON_PREFIX)
        if index >= 0:
            return json.loads(line[index + len(SUMMARY_JSON_PREFIX):])
    return None


def _group_and_port(url: str) -> tuple[str, int | None]:
    """The multicast group and port an LCM URL listens on (the query does not change them)."""
    parsed = urllib.parse.urlparse(url)
    return parsed.scheme + "://" + (parsed.hostname or ""), parsed.port


def run(*, robot_url: str, adapter_url: str, config: str | None, seed: int | None = None,
        duration_s: float | None = None) -> int:
    """Relay until SIGINT/SIGTERM (or ``duration_s``), then print the summary; returns the exit status."""
    for url in (robot_url, adapter_url):
        check_local(url)
    if _group_and_port(robot_url) == _group_and_port(adapter_url):
        raise ValueError(f"the robot and adapter URLs must use different multicast groups or ports, got {robot_url} "
                         f"and {adapter_url} (the emulator would hear its own output)")
    fault_config = load_link_faults(config)
    if seed is not None:
        fault_config = dataclasses.replace(fault_config, seed=seed)
    faults = LinkFaults(fault_config)
    handles = [lcm.LCM(with_receive_buffer(url, DEFAULT_RECEIVE_BUFFER_BYTES)) for url in (robot_url, adapter_url)]
    emulator = LinkEmulator(*handles, faults)
    stop = StopFlag()
    stop.install()
    end = None if duration_s is None else time.monotonic() + duration_s
    print(f"{READY_LINE} {robot_url} <-> {adapter_url} ({fault_config.source})", flush=True)
    emulator.run(lambda: stop() or (end is not None and time.monotonic() >= end))
    print(report(emulator.summary()), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and relay."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot-url", required=True, help="LCM URL of the robot and operator side (ttl=0)")
    parser.add_argument("--adapter-url", default=None, help="LCM URL of the adapter side (default: robot port + 1)")
    parser.add_argument("--config", default=None, help="link fault YAML (default: a perfect link)")
    parser.add_argument("--seed", type=int, default=None, help="overrides the file's seed")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    args = parser.parse_args(argv)
    adapter_url = args.adapter_url or adapter_side_url(args.robot_url)
    return run(robot_url=args.robot_url, adapter_url=adapter_url, config=args.config, seed=args.seed,
               duration_s=args.duration)


if __name__ == "__main__":
    sys.exit(main())
