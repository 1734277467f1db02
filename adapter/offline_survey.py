"""What a log holds, read once before an offline replay: messages per channel and the states' adapter periods.

``survey`` counts; ``source_line`` is the one line the replay says about where its operator command
comes from and what the log lacks; ``tick_warning`` is its warning when it answered suspiciously few
states for the robot time the log spans.
"""

from __future__ import annotations

import collections
import dataclasses
import pathlib
import struct

import lcm

from lcm_types import channels

US_PER_S = 1e6
STATE_UTIME_START, STATE_UTIME_END = 8, 16  # robot_state_t.utime: the int64 after the 8-byte fingerprint
SUSPICIOUS_FRACTION = 0.9  # a replay answering fewer than this share of the log's adapter periods warns


@dataclasses.dataclass(frozen=True)
class LogContents:
    """What a log holds, read before the replay: messages per channel and the states' adapter periods."""

    channel_counts: dict[str, int]
    periods: int  # distinct adapter periods of robot time the states fall in: the ticks a replay should run
    first_s: float  # robot time of the earliest and latest state, s
    last_s: float

    @property
    def states(self) -> int:
        """Robot states in the log."""
        return self.channel_counts.get(channels.ADAPTER_STATE, 0)

    @property
    def operator_commands(self) -> int:
        """Operator commands in the log."""
        return self.channel_counts.get(channels.OPERATOR_COMMAND, 0)


def survey(log_path: str | pathlib.Path, period_s: float) -> LogContents:
    """Count a log's messages per channel and the adapter periods its states fall in (reads it once)."""
    counts: collections.Counter[str] = collections.Counter()
    period_us, slots, utimes = round(period_s * US_PER_S), set(), []
    event_log = lcm.EventLog(str(log_path), "r")
    try:
        for event in event_log:
            counts[event.channel] += 1
            if event.channel == channels.ADAPTER_STATE and len(event.data) >= STATE_UTIME_END:
                utime = struct.unpack_from(">q", event.data, STATE_UTIME_START)[0]
                slots.add(utime // period_us)
                utimes.append(utime)
    finally:
        event_log.close()
    first, last = (min(utimes), max(utimes)) if utimes else (0, 0)
    return LogContents(dict(counts), len(slots), first / US_PER_S, last / US_PER_S)


def source_line(log_path: str | pathlib.Path, contents: LogContents) -> str:
    """The one line saying where the replay's operator command comes from and what the log lacks."""
    logged = ", ".join(sorted(contents.channel_counts))
    if contents.operator_commands:
        return (f"offline: {contents.states} robot states and {contents.operator_commands} operator commands in "
                f"{log_path}; u from each state's command_operator, the switches from operator_command (a lockstep "
                f"state waits for the command stamped at its time)")
    return (f"offline: {log_path} has no {channels.OPERATOR_COMMAND} channel (it holds {logged}): u from each of its "
            f"{contents.states} states' command_operator; the operator's switches are not in the log and are taken "
            f"as off (only a policy with follow_switches uses them)")


def tick_warning(ticks: int, contents: LogContents) -> str | None:
    """A warning line when the replay answered suspiciously few of the log's adapter periods, else None."""
    if ticks >= SUSPICIOUS_FRACTION * contents.periods:
        return None
    return (f"warning: the replay answered {ticks} states, but the log's {contents.states} states span "
            f"{contents.periods} adapter periods ({contents.first_s:.2f} to {contents.last_s:.2f} s of robot time); "
            f"the log may be out of order or have states stamped in the future of its commands")
