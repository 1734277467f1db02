"""Link faults: the typed YAML config of the link emulator and the seeded per-message decisions.

A fault file has two direction sections, ``robot_to_adapter`` and ``adapter_to_robot``, plus a
free-text ``description`` and a ``seed``. Each direction gives ``default`` faults and optional
``channels: {name: {...}}`` overrides, whose keys replace the default's for that channel only::

    robot_to_adapter:
      default: {drop_probability: 0.2}
    adapter_to_robot:
      default: {delay_ms: 40.0, jitter_ms: 2.0}
      channels:
        adapter_status: {delay_ms: 0.0}

``LinkFaults.fate`` decides, for one received message, after how long each copy is released
(none: dropped; two: duplicated). Pure logic: no LCM, no clock; the randomness is one
``numpy.random.Generator``.
"""

from __future__ import annotations

import dataclasses
import pathlib
from dataclasses import dataclass, field
import zlib
from typing import Any

import numpy as np

from common.typed_config import ConfigError, from_mapping, read_yaml_mapping

ROBOT_TO_ADAPTER = "robot_to_adapter"
ADAPTER_TO_ROBOT = "adapter_to_robot"
DIRECTIONS = (ROBOT_TO_ADAPTER, ADAPTER_TO_ROBOT)
FILE_KEYS = frozenset({"description", "seed", *DIRECTIONS})
DIRECTION_KEYS = frozenset({"default", "channels"})
MS_PER_S = 1000.0


@dataclass(frozen=True)
class ChannelFaults:
    """What happens to the messages of one channel in one direction."""

    drop_probability: float = 0.0  # each message (and each duplicate) is lost with this probability
    delay_ms: float = 0.0  # fixed added latency, ms
    jitter_ms: float = 0.0  # plus a uniform draw in [0, jitter_ms), ms (may reorder)
    reorder_probability: float = 0.0  # a message is held back by reorder_extra_ms with this probability
    reorder_extra_ms: float = 5.0  # extra delay of a held-back message, so later ones overtake it, ms
    duplicate_probability: float = 0.0  # a second copy is released after the first with this probability
    duplicate_gap_ms: float = 0.5  # the copy's release after the original's, ms

    def check(self, where: str) -> None:
        """ConfigError naming ``where`` unless probabilities are in [0, 1] and times non-negative."""
        for name in ("drop_probability", "reorder_probability", "duplicate_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{where}.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("delay_ms", "jitter_ms", "reorder_extra_ms", "duplicate_gap_ms"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"{where}.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class DirectionFaults:
    """Faults of one direction: a default and per-channel overrides."""

    default: ChannelFaults = field(default_factory=ChannelFaults)
    channels: dict[str, ChannelFaults] = field(default_factory=dict)

    def for_channel(self, channel: str) -> ChannelFaults:
        """The faults applied to ``channel``."""
        return self.channels.get(channel, self.default)


@dataclass(frozen=True)
class LinkFaultConfig:
    """A loaded fault file (defaults: a perfect link)."""

    source: str = "<no faults>"
    seed: int = 0
    directions: dict[str, DirectionFaults] = field(
        default_factory=lambda: {name: DirectionFaults() for name in DIRECTIONS})


def _direction(raw: Any, source: str, name: str) -> DirectionFaults:
    """One direction section: ``default`` and ``channels`` with keys merged onto the default."""
    if raw is None:
        return DirectionFaults()
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: '{name}' must be a mapping, got {type(raw).__name__}")
    unknown = sorted(set(raw) - DIRECTION_KEYS)
    if unknown:
        raise ConfigError(f"{source}: unknown key '{name}.{unknown[0]}'; valid keys are: default, channels")
    default = from_mapping(ChannelFaults, raw.get("default") or {}, source, f"{name}.default")
    default.check(f"{source}: {name}.default")
    overrides = raw.get("channels") or {}
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: '{name}.channels' must be a mapping of channel names")
    channels = {}
    for channel, values in overrides.items():
        where = f"{name}.channels.{channel}"
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: '{where}' must be a mapping, got {values!r}")
        merged = {**dataclasses.asdict(default), **values}
        channels[str(channel)] = from_mapping(ChannelFaults, merged, source, where)
        channels[str(channel)].check(f"{source}: {where}")
    return DirectionFaults(default, channels)


def load_link_faults(path: str | pathlib.Path | None) -> LinkFaultConfig:
    """Read a fault file strictly (unknown keys name the file); None gives a perfect link."""
    if path is None:
        return LinkFaultConfig()
    raw = read_yaml_mapping(path, kind="link fault file", known_keys=FILE_KEYS)
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f"{path}: 'seed' must be an int, got {seed!r}")
    return LinkFaultConfig(str(path), seed, {name: _direction(raw.get(name), str(path), name) for name in DIRECTIONS})


def uniform_faults(drop_probability: float = 0.0, delay_ms: float = 0.0, seed: int = 0,
                   directions: tuple[str, ...] = DIRECTIONS) -> LinkFaultConfig:
    """A config with the same loss and delay on every channel of ``directions`` (the sweep's cells)."""
    faults = ChannelFaults(drop_probability=drop_probability, delay_ms=delay_ms)
    faults.check("uniform_faults")
    return LinkFaultConfig(f"<loss {drop_probability:g}, delay {delay_ms:g} ms>", seed,
                           {name: DirectionFaults(faults if name in directions else ChannelFaults())
                            for name in DIRECTIONS})


@dataclass(frozen=True)
class MessageFate:
    """The decision for one received message."""

    delays_s: list[float]  # release of each copy that survives, s after reception (empty: dropped)
    copies: int  # copies made before drops: 1, or 2 when duplicated
    held_back: bool  # delayed extra so that later messages overtake it


class LinkFaults:
    """Seeded fault decisions for each received message."""

    def __init__(self, config: LinkFaultConfig, generator: np.random.Generator | None = None):
        self.config = config
        self.generator = generator  # one generator for everything when given (tests), else one per stream
        self._streams: dict[tuple[str, str], np.random.Generator] = {}

    def _random(self, direction: str, channel: str) -> np.random.Generator:
        """The generator of one (direction, channel) stream, seeded from the config's seed and the names.

        One generator per stream makes each stream's fates independent of how messages of other
        channels interleave with it in real time, so a seed gives the same faults run after run.
        """
        if self.generator is not None:
            return self.generator
        key = (direction, channel)
        if key not in self._streams:
            names = [zlib.crc32(name.encode()) for name in key]
            self._streams[key] = np.random.default_rng([self.config.seed, *names])
        return self._streams[key]

    def fate(self, direction: str, channel: str) -> MessageFate:
        """What happens to one message received in ``direction`` on ``channel``."""
        faults = self.config.directions[direction].for_channel(channel)
        random = self._random(direction, channel)
        base_s = (faults.delay_ms + faults.jitter_ms * random.random()) / MS_PER_S
        held_back = faults.reorder_probability > 0.0 and random.random() < faults.reorder_probability
        if held_back:
            base_s += faults.reorder_extra_ms / MS_PER_S
        copies = [base_s]
        if faults.duplicate_probability > 0.0 and random.random() < faults.duplicate_probability:
            copies.append(base_s + faults.duplicate_gap_ms / MS_PER_S)
        kept = [delay for delay in copies
                if faults.drop_probability <= 0.0 or random.random() >= faults.drop_probability]
        return MessageFate(kept, len(copies), held_back)
