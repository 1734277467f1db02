"""One precompiled ``struct`` per fixed-size message type: encode and decode in a single call.

The lcm-gen Python encoders write a message field by field through ``BytesIO``, and decoders read
it back the same way; at 500 Hz on both ends that is a fifth of the robot loop's own cost. A
message whose arrays all have constant lengths (``robot_state_t``, ``velocity_command_t``,
``ground_truth_t``) has one byte layout, so one ``struct.Struct`` packs or unpacks it whole.

The layout is derived from the generated class's own metadata (``__slots__``, ``__typenames__``,
``__dimensions__``) and checked at construction against an encoding by the generated class, so a
change to a ``.lcm`` file cannot leave it behind. The generated classes stay the reference:
``tests/test_fixed_layout.py`` holds both paths byte-equal on random messages. Only the good case
is fast: ``unpack`` returns None for anything that is not exactly one well-formed message, and the
caller then asks the generated decoder (``wire.decode_or_none``) for the reason.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Sequence
from typing import Any

_FORMAT_BY_TYPE = {"int64_t": "q", "int32_t": "i", "int16_t": "h", "int8_t": "b", "byte": "B", "boolean": "?",
                   "double": "d", "float": "f"}
_FLOAT_TYPES = frozenset({"double", "float"})


class VariableLengthError(ValueError):
    """The message type has an array whose length is a field, so it has no fixed layout."""


class FixedLayout:
    """The byte layout of one fixed-size LCM message type.

    Values travel as one flat tuple in field order (arrays flattened); ``fields[name]`` is the
    slice of that tuple holding a field, or an int index for a scalar.
    """

    def __init__(self, message_type: type):
        self.message_type = message_type
        self.fingerprint: bytes = message_type._get_packed_fingerprint()
        codes, self.fields, float_positions, position = [">8s"], {}, [], 0
        self.shapes: dict[str, tuple[int, ...]] = {}  # array fields: constant dimensions, row-major
        for name, type_name, dimensions in zip(message_type.__slots__, message_type.__typenames__,
                                               message_type.__dimensions__):
            if type_name not in _FORMAT_BY_TYPE:
                raise VariableLengthError(f"{message_type.__name__}.{name}: type {type_name} has no fixed layout")
            if dimensions is None:
                count = 1
                self.fields[name] = position
            else:
                if not all(isinstance(dimension, int) for dimension in dimensions):
                    raise VariableLengthError(f"{message_type.__name__}.{name}: array dimensions {dimensions} are "
                                              "not all constants")
                count = math.prod(dimensions)
                self.shapes[name] = tuple(dimensions)
                self.fields[name] = slice(position, position + count)
            codes.append(f"{count}{_FORMAT_BY_TYPE[type_name]}")
            if type_name in _FLOAT_TYPES:
                float_positions.extend(range(position, position + count))
            position += count
        self.struct = struct.Struct("".join(codes))
        self.size = self.struct.size
        self.num_values = position
        self._floats = operator.itemgetter(*float_positions) if len(float_positions) > 1 else None
        self._check_against_generated()

    def _check_against_generated(self) -> None:
        """Encode a sample with the generated class and with this layout; they must be equal."""
        sample = self.message_type()
        for index, (name, type_name) in enumerate(zip(self.message_type.__slots__, self.message_type.__typenames__)):
            field = self.fields[name]
            width = 1 if isinstance(field, int) else field.stop - field.start
            if type_name in _FLOAT_TYPES:
                values = [0.25 * (index + k + 1) for k in range(width)]
            elif type_name == "boolean":
                values = [(index + k) % 2 == 0 for k in range(width)]
            else:
                values = [index + k + 1 for k in range(width)]
            setattr(sample, name, values[0] if isinstance(field, int) else self.nested(name, values))
        reference = sample.encode()
        if reference != self.pack(self.values_of(sample)):
            raise RuntimeError(f"{self.message_type.__name__}: the fixed layout does not match the generated "
                               "encoder; regenerate the types (python -m tools.operate.gen_lcm_types)")

    def nested(self, name: str, flat: Sequence) -> list:
        """A flat run of values as the nested lists the generated class holds for field ``name``."""
        shape = self.shapes[name]
        nested = list(flat)
        for size in reversed(shape[1:]):
            nested = [nested[start:start + size] for start in range(0, len(nested), size)]
        return nested

    def values_of(self, message: Any) -> list:
        """The flat value list of a message object (generated class or any object with its fields)."""
        values: list = []
        for name in self.message_type.__slots__:
            value = getattr(message, name)
            if isinstance(self.fields[name], int):
                values.append(value)
            elif len(self.shapes[name]) == 1:
                values.extend(value)
            else:
                values.extend(_flatten(value))
        return values

    def pack(self, values: Sequence) -> bytes:
        """The encoded message (fingerprint included) of a flat value sequence in field order."""
        return self.struct.pack(self.fingerprint, *values)

    def unpack(self, data: bytes) -> tuple | None:
        """The flat values of exactly one well-formed message with finite floats, else None.

        None covers every bad case (wrong size, wrong fingerprint, NaN or infinity); ask
        ``wire.decode_or_none`` why. A sum of finite floats is finite unless it overflows, in which
        case this also returns None and the full check decides.
        """
        if len(data) != self.size:
            return None
        unpacked = self.struct.unpack(data)
        if unpacked[0] != self.fingerprint:
            return None
        values = unpacked[1:]
        if self._floats is not None and not math.isfinite(sum(self._floats(values))):
            return None
        return values

    def field(self, values: Sequence, name: str):
        """One field of a flat value sequence: a scalar or a flat tuple (row-major for 2-D arrays)."""
        return values[self.fields[name]]


def _flatten(value: Any) -> list:
    """The numbers of nested lists or tuples, row-major."""
    if isinstance(value, (list, tuple)):
        return [number for item in value for number in _flatten(item)]
    return [value]
