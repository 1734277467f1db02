"""What the soak reads from outside the processes: RSS and UDP queues from /proc, adapter status off LCM.

``resident_set_bytes`` reads ``VmRSS`` of ``/proc/<pid>/status``. ``udp_queues`` matches the socket
inodes in ``/proc/<pid>/fd`` with the rows of ``/proc/<pid>/net/udp`` (the process's network
namespace) bound to the LCM port, and sums their receive queue (bytes waiting to be read) and drop
counters. ``StatusListener`` follows ``adapter_status`` in a thread and keeps the latest filter
figures and their maxima; it is the only soak module that knows the wire type.
"""

from __future__ import annotations

import math
import os
import pathlib
import threading
from dataclasses import dataclass

import lcm

from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t

KIB = 1024
HANDLE_TIMEOUT_MS = 100
FILTER_FIELDS = ("dmdc_covariance_trace", "mlp_covariance_trace", "dmdc_weight_norm", "mlp_weight_norm")
SOCKET_LINK_PREFIX = "socket:["


def resident_set_bytes(pid: int) -> int | None:
    """Resident set size of ``pid``, bytes; None when the process is gone."""
    try:
        text = pathlib.Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * KIB
    return None


@dataclass(frozen=True)
class UdpQueue:
    """The UDP sockets of one process on one port: bytes queued for reading and packets dropped."""

    rx_queue_bytes: int
    drops: int
    sockets: int


def _socket_inodes(pid: int) -> set[int]:
    """Inodes of the sockets ``pid`` holds open."""
    inodes = set()
    fd_dir = pathlib.Path(f"/proc/{pid}/fd")
    for entry in fd_dir.iterdir():
        try:
            target = os.readlink(entry)
        except OSError:
            continue  # closed meanwhile
        if target.startswith(SOCKET_LINK_PREFIX):
            inodes.add(int(target[len(SOCKET_LINK_PREFIX):-1]))
    return inodes


def udp_queues(pid: int, port: int) -> UdpQueue | None:
    """Receive queue and drops summed over ``pid``'s UDP sockets bound to ``port``; None when gone."""
    try:
        inodes = _socket_inodes(pid)
        rows = pathlib.Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    queued = drops = count = 0
    for row in rows:
        fields = row.split()  # sl local rem st tx:rx tr:when retrnsmt uid timeout inode ref pointer drops
        local_port = int(fields[1].split(":")[1], 16)
        if local_port != port or int(fields[9]) not in inodes:
            continue
        queued += int(fields[4].split(":")[1], 16)
        drops += int(fields[12])
        count += 1
    return UdpQueue(queued, drops, count)


class StatusListener:
    """Latest adapter_status_t filter figures and their maxima since the last ``take``, from a thread."""

    def __init__(self, url: str):
        self._lcm = lcm.LCM(url)
        self._lock = threading.Lock()
        self._latest: dict[str, float] = {}
        self._maxima: dict[str, float] = {}
        self.messages = 0
        self.non_finite = 0  # statuses with a non-finite filter figure
        self._subscription = self._lcm.subscribe(channels.ADAPTER_STATUS, self._on_status)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="soak-status", daemon=True)
        self._thread.start()

    def _on_status(self, _channel: str, data: bytes) -> None:
        """Keep the filter figures of one status."""
        message = adapter_status_t.decode(data)
        values = {name: float(getattr(message, name)) for name in FILTER_FIELDS}
        with self._lock:
            self.messages += 1
            self.non_finite += not all(math.isfinite(value) for value in values.values())
            self._latest = values
            for name, value in values.items():
                self._maxima[name] = max(self._maxima.get(name, value), value)

    def _spin(self) -> None:
        """Handle messages until closed."""
        while self._running:
            self._lcm.handle_timeout(HANDLE_TIMEOUT_MS)

    def take(self) -> tuple[dict[str, float], dict[str, float]]:
        """(latest figures, maxima since the previous take); empty before the first status."""
        with self._lock:
            latest, maxima = dict(self._latest), dict(self._maxima)
            self._maxima = dict(self._latest)
        return latest, maxima

    def close(self) -> None:
        """Stop the thread and unsubscribe."""
        self._running = False
        self._thread.join(timeout=2.0 * HANDLE_TIMEOUT_MS / 1000.0 + 1.0)
        self._lcm.unsubscribe(self._subscription)
