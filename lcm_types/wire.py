"""Codec edge for LCM bytes: decode into generated messages without raising, and count failures.

The lcm-gen decoders raise on a short buffer or a wrong fingerprint, but silently accept
trailing bytes, a negative array length and non-finite floats. ``decode_or_none`` checks all of
these and returns a reason instead of raising, so a receive loop never dies on a bad packet.
Besides the edge modules that turn messages into typed values, this is the only importer of the
generated types.
"""

from __future__ import annotations

import collections
import dataclasses
import io
import math
import struct
from typing import Any

from lcm_types import channels
from lcm_types.cheetah_lcm import (
    adapter_status_t,
    command_tape_t,
    ground_truth_t,
    robot_state_t,
    velocity_command_t,
)

FINGERPRINT_BYTES = 8
FLOAT_TYPE_NAMES = frozenset({"double", "float"})

MESSAGE_TYPES: tuple[type, ...] = (
    robot_state_t,
    velocity_command_t,
    command_tape_t,
    adapter_status_t,
    ground_truth_t,
)

CHANNEL_MESSAGE_TYPES: dict[str, type] = {
    channels.ADAPTER_STATE: robot_state_t,
    channels.OPERATOR_COMMAND: velocity_command_t,
    channels.ADAPTER_TAPE: command_tape_t,
    channels.ADAPTER_STATUS: adapter_status_t,
    channels.GROUND_TRUTH: ground_truth_t,
}


def fingerprint(message_type: type) -> bytes:
    """The 8-byte LCM fingerprint that starts every encoded ``message_type``."""
    return message_type._get_packed_fingerprint()


_TYPES_BY_FINGERPRINT: dict[bytes, type] = {fingerprint(t): t for t in MESSAGE_TYPES}


def type_for_data(data: bytes) -> type | None:
    """The project message type whose fingerprint starts ``data``, or None if unknown."""
    return _TYPES_BY_FINGERPRINT.get(bytes(data[:FINGERPRINT_BYTES]))


def decode_or_none(message_type: type, data: bytes, require_finite: bool = True) -> tuple[Any | None, str | None]:
    """Decode ``data`` as ``message_type``: ``(message, None)`` or ``(None, reason)``, never raises."""
    data = bytes(data)
    name = message_type.__name__
    if len(data) < FINGERPRINT_BYTES:
        return None, f"{len(data)} bytes is too short for a {name} fingerprint"
    if data[:FINGERPRINT_BYTES] != fingerprint(message_type):
        found = type_for_data(data)
        actual = found.__name__ if found else f"unknown fingerprint {data[:FINGERPRINT_BYTES].hex()}"
        return None, f"expected {name}, got {actual}"
    buffer = io.BytesIO(data)
    try:
        message = message_type.decode(buffer)
    except (struct.error, ValueError) as error:
        return None, f"{name} truncated or malformed ({len(data)} bytes): {error}"
    trailing = len(data) - buffer.tell()
    if trailing:
        return None, f"{trailing} unexpected trailing bytes after {name}"
    problem = _length_problem(message) or (_finiteness_problem(message) if require_finite else None)
    if problem:
        return None, f"{name}: {problem}"
    return message, None


def _length_problem(message: Any) -> str | None:
    """Name a variable-length count field that is negative, or return None."""
    for dimensions in message.__dimensions__:
        for dimension in dimensions or ():
            if isinstance(dimension, str) and getattr(message, dimension) < 0:
                return f"negative length field {dimension} = {getattr(message, dimension)}"
    return None


def _finiteness_problem(message: Any) -> str | None:
    """Name the first float field holding NaN or infinity, or return None."""
    for slot, type_name in zip(message.__slots__, message.__typenames__):
        if type_name in FLOAT_TYPE_NAMES and not all(math.isfinite(v) for v in _flatten(getattr(message, slot))):
            return f"non-finite value in field {slot}"
    return None


def _flatten(value: Any) -> list[float]:
    """All numbers in a scalar or a nested list or tuple, in order."""
    if isinstance(value, (list, tuple)):
        return [number for item in value for number in _flatten(item)]
    return [value]


@dataclasses.dataclass
class BadMessageCounter:
    """Counts messages that failed ``decode_or_none``, per channel, and keeps the last reason."""

    counts: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    last_reason: dict[str, str] = dataclasses.field(default_factory=dict)

    def record(self, channel: str, reason: str) -> None:
        """Count one bad message on ``channel``."""
        self.counts[channel] += 1
        self.last_reason[channel] = reason

    def decode(self, channel: str, message_type: type, data: bytes, require_finite: bool = True) -> Any | None:
        """Decode ``data``; on failure count it against ``channel`` and return None."""
        message, reason = decode_or_none(message_type, data, require_finite)
        if message is None:
            self.record(channel, reason)
        return message

    @property
    def total(self) -> int:
        """Bad messages over all channels."""
        return sum(self.counts.values())

    def summary(self) -> str:
        """One line per channel: count and last reason; empty when nothing went wrong."""
        return "\n".join(
            f"{channel}: {count} bad, last: {self.last_reason[channel]}"
            for channel, count in sorted(self.counts.items())
        )
