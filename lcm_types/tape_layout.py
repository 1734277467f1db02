"""command_tape_t in one ``struct`` call per tape length, both ways: the adapter packs, the robot unpacks.

A tape's only variable-length field is ``delta_u`` (``num_steps`` rows of 3), so each tape length
has one byte layout: the fingerprint, the header fields, then the rows. ``TAPE_LAYOUT.pack`` and
``TAPE_LAYOUT.unpack`` use it; the generated class stays the reference they are tested against
(tests/test_answer_path.py: byte-equal encoding; tests/test_tape_decoding.py: the same tapes and
bad-input counts). As with ``lcm_types.fixed_layout``, only the good case is fast: ``unpack``
returns None for anything that is not exactly one well-formed tape with finite floats, and the
receive path then asks the generated decoder why (``BadInputLog.decode_values``).
"""

from __future__ import annotations

import functools
import math
import struct

import numpy as np

from lcm_types import wire
from lcm_types.cheetah_lcm import command_tape_t

HEADER_FORMAT = ">8sqqqqdbi"  # fingerprint, utime, sequence, answers_sequence, answers_utime, step_s, policy, num_steps
ROW_SIZE = command_tape_t.COMMAND_SIZE


class TapeLayout:
    """The byte layouts of command_tape_t, one per tape length."""

    message_type = command_tape_t
    header = struct.Struct(HEADER_FORMAT)
    row_bytes = 8 * ROW_SIZE

    def __init__(self) -> None:
        self.fingerprint = wire.fingerprint(command_tape_t)

    def pack(self, utime: int, sequence: int, answers_sequence: int, answers_utime: int, step_s: float, policy: int,
             delta_u: np.ndarray) -> bytes:
        """The bytes of a tape whose rows are ``delta_u`` ((steps, 3) floats, at most MAX_STEPS)."""
        return _tape_struct(len(delta_u)).pack(self.fingerprint, int(utime), int(sequence), int(answers_sequence),
                                               int(answers_utime), float(step_s), int(policy), len(delta_u),
                                               *delta_u.ravel().tolist())

    def unpack(self, data: bytes) -> tuple | None:
        """(utime, sequence, answers_sequence, answers_utime, step_s, policy, num_steps, delta_u flat) or None."""
        if len(data) < self.header.size:
            return None
        fingerprint, *head = self.header.unpack_from(data)
        steps = head[-1]
        if fingerprint != self.fingerprint or steps < 0 or len(data) != self.header.size + steps * self.row_bytes:
            return None
        delta_u = _rows_struct(steps).unpack_from(data, self.header.size)
        if not math.isfinite(head[4] + sum(delta_u)):  # finite unless a value is not, or the sum overflows
            return None
        return (*head, delta_u)

    @staticmethod
    def values_of(message: command_tape_t) -> tuple:
        """The same flat values from a decoded generated message."""
        delta_u = tuple(float(value) for row in message.delta_u for value in row)
        return (message.utime, message.sequence, message.answers_sequence, message.answers_utime, message.step_s,
                message.policy, message.num_steps, delta_u)


@functools.lru_cache(maxsize=None)
def _tape_struct(steps: int) -> struct.Struct:
    """A whole tape of ``steps`` steps, fingerprint included."""
    return struct.Struct(f"{HEADER_FORMAT}{steps * ROW_SIZE}d")


@functools.lru_cache(maxsize=None)
def _rows_struct(steps: int) -> struct.Struct:
    """delta_u of a tape of ``steps`` steps."""
    return struct.Struct(f">{steps * ROW_SIZE}d")


TAPE_LAYOUT = TapeLayout()
