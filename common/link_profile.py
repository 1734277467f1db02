"""Link profiles: a YAML file that selects the LCM URL and tunes the robot and adapter processes.

A profile has up to three top-level keys: ``lcm_url``, ``robot_process`` (fields of
``robot_sim.robot_loop.RobotLoopConfig``) and ``adapter_process`` (fields of
``adapter.adapter_loop.AdapterLoopConfig``), plus a free-text ``description``. Each process reads
only its own section, through the same strict loader as the scenario files, so a mistyped key is
an error naming the file. Without a profile every value takes its dataclass default and the URL
its ttl=0 default. ``config/real_robot.yaml`` is the profile for a real Mini Cheetah.
"""

from __future__ import annotations

import pathlib
import urllib.parse
from dataclasses import dataclass, field
from typing import Any, TypeVar

from common.typed_config import ConfigError, from_mapping, read_yaml_mapping

T = TypeVar("T")
PROFILE_KEYS = frozenset({"description", "lcm_url", "robot_process", "adapter_process"})
RECEIVE_BUFFER_KEY = "recv_buf_size"
DEFAULT_RECEIVE_BUFFER_BYTES = 2_097_152  # for peers that may run faster than real time (host rmem_max: 4 MiB)


@dataclass(frozen=True)
class LinkProfile:
    """A loaded profile: the URL it names (None to use the default) and its raw process sections."""

    source: str = "<defaults>"
    lcm_url: str | None = None
    sections: dict[str, Any] = field(default_factory=dict)

    def section(self, name: str, cls: type[T]) -> T:
        """The dataclass ``cls`` built from section ``name`` (defaults when absent)."""
        return from_mapping(cls, self.sections.get(name) or {}, source=self.source, prefix=name)


def load_profile(path: str | pathlib.Path | None) -> LinkProfile:
    """Read a profile file; None gives the defaults."""
    if path is None:
        return LinkProfile()
    raw = read_yaml_mapping(path, kind="profile file", known_keys=PROFILE_KEYS)
    url = raw.get("lcm_url")
    if url is not None and not isinstance(url, str):
        raise ConfigError(f"{path}: 'lcm_url' must be a string, got {url!r}")
    sections = {name: raw[name] for name in ("robot_process", "adapter_process") if name in raw}
    return LinkProfile(str(path), url, sections)


def with_receive_buffer(url: str, size_bytes: int) -> str:
    """``url`` with ``recv_buf_size`` set for a ``udpm://`` URL that does not set it already."""
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme != "udpm" or size_bytes <= 0:
        return url
    query = urllib.parse.parse_qs(parsed.query)
    if RECEIVE_BUFFER_KEY in query:
        return url
    separator = "&" if parsed.query else ""
    return parsed._replace(query=f"{parsed.query}{separator}{RECEIVE_BUFFER_KEY}={size_bytes}").geturl()
