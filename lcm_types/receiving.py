"""Receive side of the wire: count bad messages per channel and reason, log them rate-limited, drain.

Both edge modules (``robot_sim/lcm_bridge.py`` and ``adapter/lcm_bridge.py``) decode through
``BadInputLog.decode`` so a malformed, truncated or wrong-type packet is counted under a short
reason kind, logged at most once per ``log_interval_s`` per channel and kind, and never raises.
``handle_pending`` runs the LCM handlers of every message already queued, or waits for one with a
timeout, using ``select`` on the LCM file descriptor rather than a blocking ``handle()``.
"""

from __future__ import annotations

import collections
import logging
import math
import select
import time
from collections.abc import Callable
from typing import Any

import lcm

from lcm_types import wire
from lcm_types.fixed_layout import FixedLayout

LOG_INTERVAL_S = 5.0  # at most one log line per channel and reason kind in this time

# Reason kinds, the keys of the counts.
TOO_SHORT = "too_short"
UNKNOWN_TYPE = "unknown_type"
WRONG_TYPE = "wrong_type"
TRUNCATED = "truncated"
TRAILING_BYTES = "trailing_bytes"
BAD_LENGTH = "bad_length"
NON_FINITE = "non_finite"
MALFORMED = "malformed"
REJECTED = "rejected"  # decoded, but failed a semantic check of the receiver

_KIND_BY_WORDING = (("truncated", TRUNCATED), ("trailing", TRAILING_BYTES), ("negative length", BAD_LENGTH),
                    ("non-finite", NON_FINITE))

logger = logging.getLogger("cheetah_adapt.lcm")


def reason_kind(message_type: type, data: bytes, reason: str) -> str:
    """Short kind of a ``wire.decode_or_none`` failure of ``data`` as ``message_type``."""
    if len(data) < wire.FINGERPRINT_BYTES:
        return TOO_SHORT
    if bytes(data[:wire.FINGERPRINT_BYTES]) != wire.fingerprint(message_type):
        return WRONG_TYPE if wire.type_for_data(data) is not None else UNKNOWN_TYPE
    for wording, kind in _KIND_BY_WORDING:
        if wording in reason:
            return kind
    return MALFORMED


class BadInputLog:
    """Counts of bad messages per (channel, kind), with rate-limited warnings."""

    def __init__(self, log_interval_s: float = LOG_INTERVAL_S, clock: Callable[[], float] = time.monotonic):
        self.counts: collections.Counter[tuple[str, str]] = collections.Counter()
        self.last_reason: dict[str, str] = {}
        self._log_interval_s = log_interval_s
        self._clock = clock
        self._last_logged: dict[tuple[str, str], float] = {}
        self._suppressed: collections.Counter[tuple[str, str]] = collections.Counter()

    def decode(self, channel: str, message_type: type, data: bytes) -> Any | None:
        """The decoded message, or None after counting and logging why it was bad."""
        message, reason = wire.decode_or_none(message_type, data, require_finite=False)
        if message is None:
            self.record(channel, reason_kind(message_type, data, reason), reason)
            return None
        field = non_finite_field(message)
        if field is not None:
            self.record(channel, NON_FINITE, f"{message_type.__name__}: non-finite value in field {field}")
            return None
        return message

    def decode_values(self, channel: str, layout: FixedLayout, data: bytes) -> tuple | None:
        """The flat values of a fixed-layout message (one ``struct`` call), or None after counting why.

        A packet the fast path refuses goes through ``decode`` for the same reason and count as the
        generated decoder gives; one it then accepts (a sum of floats that overflowed) is returned.
        """
        values = layout.unpack(data)
        if values is not None:
            return values
        message = self.decode(channel, layout.message_type, data)
        return None if message is None else tuple(layout.values_of(message))

    def record(self, channel: str, kind: str, reason: str) -> None:
        """Count one bad message and log it unless this channel and kind logged recently."""
        key = (channel, kind)
        self.counts[key] += 1
        self.last_reason[channel] = reason
        now = self._clock()
        last = self._last_logged.get(key)
        if last is not None and now - last < self._log_interval_s:
            self._suppressed[key] += 1
            return
        more = f" ({self._suppressed[key]} more since the last report)" if self._suppressed[key] else ""
        logger.warning("bad message on %s [%s]: %s%s", channel, kind, reason, more)
        self._last_logged[key] = now
        self._suppressed[key] = 0

    @property
    def total(self) -> int:
        """Bad messages over all channels and kinds."""
        return sum(self.counts.values())

    def by_channel(self) -> dict[str, dict[str, int]]:
        """Counts as ``{channel: {kind: count}}``, for summaries and JSON."""
        nested: dict[str, dict[str, int]] = collections.defaultdict(dict)
        for (channel, kind), count in sorted(self.counts.items()):
            nested[channel][kind] = count
        return dict(nested)


def non_finite_field(message: Any) -> str | None:
    """The first float field of a decoded message holding NaN or infinity, or None.

    Same answer as ``wire.decode_or_none``'s own check, about ten times faster (it runs on every
    500 Hz state): a sum of finite numbers is finite unless it overflows, and only then are the
    numbers looked at one by one.
    """
    for slot, type_name in zip(message.__slots__, message.__typenames__):
        if type_name not in wire.FLOAT_TYPE_NAMES:
            continue
        value = getattr(message, slot)
        rows = value if isinstance(value, (list, tuple)) else [value]
        flat = [number for row in rows for number in row] if rows and isinstance(rows[0], (list, tuple)) else rows
        if not math.isfinite(sum(flat)) and not all(math.isfinite(number) for number in flat):
            return slot
    return None


def handle_pending(lcm_handle: lcm.LCM, timeout_s: float = 0.0) -> int:
    """Handle every queued message; if none is queued wait up to ``timeout_s`` for one. Returns the count."""
    handled = 0
    wait_s = max(0.0, timeout_s)
    file_descriptor = lcm_handle.fileno()
    while select.select([file_descriptor], [], [], wait_s)[0]:
        if lcm_handle.handle_timeout(0) <= 0:
            break
        handled += 1
        wait_s = 0.0
    return handled


class DecodingSubscriptions:
    """LCM subscriptions that decode each message to a plain value, count it, and hand it on.

    The one receive path of both edge modules: a bad packet goes to ``bad_input`` and is dropped,
    a good one is converted by ``convert`` and passed to ``callback``; ``received`` counts the good
    ones per channel.
    """

    def __init__(self, lcm_handle: lcm.LCM, bad_input: BadInputLog):
        self.lcm, self.bad_input = lcm_handle, bad_input
        self.received: dict[str, int] = {}
        self._subscriptions: list[Any] = []

    def subscribe(self, channel: str, message_type: type, convert: Callable[[Any], Any],
                  callback: Callable[[Any], None]) -> None:
        """Decode ``channel`` as ``message_type``, convert, and call ``callback`` with the value."""
        self._subscribe(channel, lambda received, data: self.bad_input.decode(received, message_type, data),
                        convert, callback)

    def subscribe_values(self, channel: str, layout: FixedLayout, convert: Callable[[tuple], Any],
                         callback: Callable[[Any], None]) -> None:
        """As ``subscribe`` for a fixed-layout type: ``convert`` takes the flat value tuple."""
        self._subscribe(channel, lambda received, data: self.bad_input.decode_values(received, layout, data),
                        convert, callback)

    def _subscribe(self, channel: str, decode: Callable[[str, bytes], Any], convert: Callable[[Any], Any],
                   callback: Callable[[Any], None]) -> None:
        self.received[channel] = 0

        def handle(received_channel: str, data: bytes) -> None:
            decoded = decode(received_channel, data)
            if decoded is not None:
                self.received[received_channel] += 1
                callback(convert(decoded))

        self._subscriptions.append(self.lcm.subscribe(channel, handle))

    def close(self) -> None:
        """Unsubscribe everything."""
        for subscription in self._subscriptions:
            self.lcm.unsubscribe(subscription)
        self._subscriptions = []
