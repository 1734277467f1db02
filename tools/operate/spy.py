"""Terminal lcm-spy: per channel, the message type (by LCM fingerprint), rate, jitter and bandwidth.

Subscribes to every channel (".*") and prints a table every ``--refresh`` seconds; with
``--duration S`` it stops after S seconds, prints a final table and exits 0. ``--show CHANNEL``
adds the decoded fields of the latest message on that channel. ``win_Hz``, the intervals and the
bandwidth are taken over the last ``--window`` seconds of arrivals; ``run_Hz`` is the mean rate
over the whole run, from the channel's first message to its last, so a channel that carried
thousands of messages and then stopped still shows the rate it ran at. The multicast self-test's
channels (``LCM_SELF_TEST_*``, sent by this project's processes at start-up) are not shown.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import statistics
import sys
import time
from typing import Any, TextIO

import lcm

from lcm_types import wire
from common.lcm_url import SELF_TEST_CHANNEL_PREFIX, add_lcm_url_argument, multicast_self_test, resolve_lcm_url

WINDOW_S = 2.0
REFRESH_S = 1.0
MS_PER_S = 1000.0
BYTES_PER_KB = 1000.0
INTERVAL_PERCENTILE = 0.99
MAX_ROWS_SHOWN = 5
CLEAR_SCREEN = "\x1b[H\x1b[2J"
ALL_CHANNELS = ".*"


@dataclasses.dataclass(frozen=True)
class ChannelSummary:
    """One row of the table."""

    channel: str
    type_name: str
    count: int
    rate_hz: float  # over the window
    run_rate_hz: float  # first to last message of the whole run
    interval_std_ms: float
    interval_p99_ms: float
    kilobytes_per_s: float


def type_label(data: bytes) -> str:
    """Name of the project type whose fingerprint starts ``data``, else ``?<fingerprint hex>``."""
    message_type = wire.type_for_data(data)
    if message_type is not None:
        return message_type.__name__
    return "?" + bytes(data[: wire.FINGERPRINT_BYTES]).hex()


def percentile(values: list[float], fraction: float) -> float:
    """Nearest-rank percentile of a non-empty list."""
    ordered = sorted(values)
    rank = max(1, math.ceil(fraction * len(ordered)))
    return ordered[rank - 1]


@dataclasses.dataclass
class ChannelStats:
    """Arrival times and sizes on one channel over a sliding window, plus the latest message."""

    window_s: float
    count: int = 0
    latest: bytes = b""
    first_s: float = math.nan
    last_s: float = math.nan
    arrivals: collections.deque = dataclasses.field(default_factory=collections.deque)

    def record(self, t_s: float, data: bytes) -> None:
        """Add one message that arrived at ``t_s`` (seconds, monotonic)."""
        self.count += 1
        self.latest = data
        self.first_s = t_s if self.count == 1 else self.first_s
        self.last_s = t_s
        self.arrivals.append((t_s, len(data)))
        self._forget_before(t_s - self.window_s)

    def summarize(self, channel: str, now_s: float) -> ChannelSummary:
        """Rate, interval spread and bandwidth over the window ending at ``now_s``."""
        self._forget_before(now_s - self.window_s)
        times = [t for t, _ in self.arrivals]
        intervals = [later - earlier for earlier, later in zip(times, times[1:])]
        span_s = times[-1] - times[0] if len(times) > 1 else 0.0
        rate_hz = len(intervals) / span_s if span_s > 0 else 0.0
        mean_bytes = statistics.fmean(size for _, size in self.arrivals) if self.arrivals else 0.0
        return ChannelSummary(
            channel=channel,
            type_name=type_label(self.latest),
            count=self.count,
            rate_hz=rate_hz,
            run_rate_hz=self.run_rate_hz(),
            interval_std_ms=statistics.pstdev(intervals) * MS_PER_S if intervals else math.nan,
            interval_p99_ms=percentile(intervals, INTERVAL_PERCENTILE) * MS_PER_S if intervals else math.nan,
            kilobytes_per_s=rate_hz * mean_bytes / BYTES_PER_KB,
        )

    def run_rate_hz(self) -> float:
        """Mean rate from the first message to the last, 0 before two messages."""
        span_s = self.last_s - self.first_s
        return (self.count - 1) / span_s if self.count > 1 and span_s > 0 else 0.0

    def _forget_before(self, t_s: float) -> None:
        """Drop arrivals older than ``t_s``."""
        while self.arrivals and self.arrivals[0][0] < t_s:
            self.arrivals.popleft()


class SpyMonitor:
    """Statistics for every channel seen."""

    def __init__(self, window_s: float = WINDOW_S):
        self.window_s = window_s
        self.channels: dict[str, ChannelStats] = {}
        self.self_test_messages = 0  # on LCM_SELF_TEST_* channels, counted but not shown

    def record(self, channel: str, t_s: float, data: bytes) -> None:
        """Add one message on ``channel`` (a self-test message is only counted)."""
        if channel.startswith(SELF_TEST_CHANNEL_PREFIX):
            self.self_test_messages += 1
            return
        if channel not in self.channels:
            self.channels[channel] = ChannelStats(self.window_s)
        self.channels[channel].record(t_s, data)

    def summaries(self, now_s: float) -> list[ChannelSummary]:
        """One summary per channel, sorted by channel name."""
        return [self.channels[name].summarize(name, now_s) for name in sorted(self.channels)]


def format_table(summaries: list[ChannelSummary]) -> str:
    """The summaries as an aligned text table."""
    header = ("channel", "type", "count", "win_Hz", "run_Hz", "dt_std_ms", "dt_p99_ms", "kB/s")
    rows = [
        (s.channel, s.type_name, str(s.count), f"{s.rate_hz:.1f}", f"{s.run_rate_hz:.1f}",
         f"{s.interval_std_ms:.2f}", f"{s.interval_p99_ms:.2f}", f"{s.kilobytes_per_s:.2f}")
        for s in summaries
    ]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in [header, *rows]]
    return "\n".join(lines if rows else [*lines, "(no messages yet)"])


def format_value(value: Any) -> str:
    """A field value for display: numbers compact, long variable-length arrays cut short."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        shown = ", ".join(format_value(item) for item in value[:MAX_ROWS_SHOWN])
        more = f", ... ({len(value)} in all)" if len(value) > MAX_ROWS_SHOWN else ""
        return f"[{shown}{more}]"
    return str(value)


def format_message(channel: str, data: bytes) -> str:
    """Decoded fields of one message, one per line, or why it could not be decoded."""
    message_type = wire.type_for_data(data)
    if message_type is None:
        return f"{channel}: unknown type {type_label(data)}, {len(data)} bytes"
    message, reason = wire.decode_or_none(message_type, data, require_finite=False)
    if message is None:
        return f"{channel}: {reason}"
    fields = [f"  {slot} = {format_value(getattr(message, slot))}" for slot in message.__slots__]
    return "\n".join([f"{channel} ({message_type.__name__}):", *fields])


def render(monitor: SpyMonitor, now_s: float, show_channel: str | None) -> str:
    """The full screen: the table and, if asked for, the latest message on one channel."""
    text = format_table(monitor.summaries(now_s))
    if show_channel is not None:
        stats = monitor.channels.get(show_channel)
        latest = format_message(show_channel, stats.latest) if stats else f"{show_channel}: nothing received"
        text = f"{text}\n\n{latest}"
    return text


def run(
    *,
    lcm_url: str,
    duration_s: float | None = None,
    show_channel: str | None = None,
    refresh_s: float = REFRESH_S,
    window_s: float = WINDOW_S,
    out: TextIO = sys.stdout,
) -> int:
    """Spy on ``lcm_url`` until ``duration_s`` passes (or Ctrl-C), then print the final table."""
    ok, message = multicast_self_test(lcm_url)
    if not ok:
        print(message, file=sys.stderr)
    try:
        lcm_handle = lcm.LCM(lcm_url)
    except RuntimeError as error:
        print(f"spy: cannot open {lcm_url}: {error}", file=sys.stderr)
        return 1
    monitor = SpyMonitor(window_s)
    lcm_handle.subscribe(ALL_CHANNELS, lambda channel, data: monitor.record(channel, time.monotonic(), data))
    start_s = time.monotonic()
    end_s = math.inf if duration_s is None else start_s + duration_s
    clear = CLEAR_SCREEN if out.isatty() else ""
    next_refresh_s = start_s + refresh_s
    try:
        while (now_s := time.monotonic()) < end_s:
            if now_s >= next_refresh_s:
                print(f"{clear}{render(monitor, now_s, show_channel)}\n", file=out, flush=True)
                next_refresh_s = max(next_refresh_s + refresh_s, now_s)
            wait_s = min(end_s, next_refresh_s) - now_s
            lcm_handle.handle_timeout(max(1, int(wait_s * MS_PER_S)))
    except KeyboardInterrupt:
        pass
    print(f"final, {time.monotonic() - start_s:.1f} s on {lcm_url}:", file=out)
    print(render(monitor, time.monotonic(), show_channel), file=out, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the spy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_lcm_url_argument(parser)
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    parser.add_argument("--show", metavar="CHANNEL", default=None, help="print the latest message on CHANNEL")
    parser.add_argument("--refresh", type=float, default=REFRESH_S, help="seconds between tables")
    parser.add_argument("--window", type=float, default=WINDOW_S, help="seconds of arrivals behind the rates")
    args = parser.parse_args(argv)
    return run(
        lcm_url=resolve_lcm_url(args.lcm_url),
        duration_s=args.duration,
        show_channel=args.show,
        refresh_s=args.refresh,
        window_s=args.window,
    )


if __name__ == "__main__":
    sys.exit(main())
