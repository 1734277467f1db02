"""Operator timeline: publishes timed velocity commands on ``operator_command``, following robot time.

    python -m tools.operate.operator_timeline --timeline config/timelines/forward_1ms.yaml [--lcm-url URL]

A timeline is a YAML list of ``{t: seconds, command: [omega_z, v_x, v_y], flags: [names]}``
entries in time order; each holds from its ``t`` until the next (zero before the first).
``flags`` lists operator switches (adaptation_enable, mlp_finetune, dmdc_finetune, estop) or
gives the bit field as an integer. The clock is the robot's: at the first state of every 20 ms of
robot time (and at a lockstep resend of it) the command for that state's time is published with
``utime`` set to the state's utime, so the timeline works in real-time, fast and lockstep modes,
and a lockstep robot or adapter started with ``--sync-operator`` can wait for it. Before any state
arrives, the command for t = 0 is sent with utime 0 every ``KEEPALIVE_S``. Runs until SIGINT/SIGTERM.
``--rt-priority`` and ``--cpus`` (``common.realtime``) schedule it as ``tools.operate.launch
--realtime-scheduling`` does: with robot and adapter under SCHED_FIFO, an ordinary-scheduled timeline
waits behind them and the host's load, and a synced lockstep run waits for it at every point.
"""

from __future__ import annotations

import argparse
import bisect
import pathlib
import sys
import time
from dataclasses import dataclass
from typing import Protocol

import lcm
import numpy as np
import yaml

from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t, velocity_command_t
from lcm_types.fixed_layout import FixedLayout
from lcm_types.receiving import BadInputLog, handle_pending
from common.lcm_url import add_lcm_url_argument, multicast_self_test, resolve_lcm_url_saying
from common.realtime import (OPERATOR_RT_PRIORITY, RealtimeRefused, RealtimeRequest, add_realtime_arguments,
                             apply_realtime, request_from_arguments)
from common.link_profile import DEFAULT_RECEIVE_BUFFER_BYTES, load_profile, with_receive_buffer
from common.stop_flag import StopFlag

KEEPALIVE_S = 0.1  # wall time between commands when no new robot state arrives
PERIOD_US = 20_000  # one command per this much robot time (the adapter period)
FLAG_BITS = {
    "adaptation_enable": velocity_command_t.FLAG_ADAPTATION_ENABLE,
    "mlp_finetune": velocity_command_t.FLAG_MLP_FINETUNE,
    "dmdc_finetune": velocity_command_t.FLAG_DMDC_FINETUNE,
    "estop": velocity_command_t.FLAG_ESTOP,
}


class CommandSource(Protocol):
    """What the publisher sends: a timeline, or a live operator such as ``tools.operate.teleop``."""

    def at(self, t_s: float) -> tuple[np.ndarray, int]:
        """Command [omega_z, v_x, v_y] and flag bits in force at robot time ``t_s``."""


class TimelineError(ValueError):
    """A timeline file is malformed."""


@dataclass(frozen=True)
class Timeline:
    """Piecewise-constant operator commands over robot time."""

    times_s: tuple[float, ...]
    commands: tuple[tuple[float, float, float], ...]
    flags: tuple[int, ...]

    def at(self, t_s: float) -> tuple[np.ndarray, int]:
        """Command [omega_z, v_x, v_y] and flag bits in force at robot time ``t_s``."""
        index = bisect.bisect_right(self.times_s, t_s) - 1
        if index < 0:
            return np.zeros(3), 0
        return np.array(self.commands[index]), self.flags[index]


def _flag_bits(value: object, where: str) -> int:
    """Flag bits from a list of names or an integer."""
    if value is None:
        return 0
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, list) and all(name in FLAG_BITS for name in value):
        return sum(FLAG_BITS[name] for name in set(value))
    raise TimelineError(f"{where}: flags must be an integer or a list of {sorted(FLAG_BITS)}, got {value!r}")


def load_timeline(path: str | pathlib.Path) -> Timeline:
    """Read and check a timeline file."""
    raw = yaml.safe_load(pathlib.Path(path).read_text())
    if not isinstance(raw, list) or not raw:
        raise TimelineError(f"{path}: a timeline is a non-empty YAML list of {{t, command, flags}} entries")
    times, commands, flags = [], [], []
    for index, entry in enumerate(raw):
        where = f"{path} entry {index}"
        if not isinstance(entry, dict) or set(entry) - {"t", "command", "flags"} or "t" not in entry:
            raise TimelineError(f"{where}: needs keys t, command and optionally flags, got {entry!r}")
        command = entry.get("command", [0.0, 0.0, 0.0])
        if not (isinstance(command, list) and len(command) == 3 and all(isinstance(v, (int, float)) for v in command)):
            raise TimelineError(f"{where}: command must be [omega_z, v_x, v_y], got {command!r}")
        if times and entry["t"] < times[-1]:
            raise TimelineError(f"{where}: times must not decrease ({entry['t']} after {times[-1]})")
        times.append(float(entry["t"]))
        commands.append(tuple(float(v) for v in command))
        flags.append(_flag_bits(entry.get("flags"), where))
    return Timeline(tuple(times), tuple(commands), tuple(flags))


STATE_LAYOUT = FixedLayout(robot_state_t)  # every state is read for its clock: one struct call each
_SEQUENCE, _UTIME = STATE_LAYOUT.fields["sequence"], STATE_LAYOUT.fields["utime"]


class TimelinePublisher:
    """Sends the timeline's command for each 20 ms of robot time it sees."""

    def __init__(self, timeline: CommandSource, url: str):
        self.timeline = timeline
        self.lcm = lcm.LCM(url)
        self.bad_input = BadInputLog()
        self.sent = 0
        self._sequence = 0
        self._answered: tuple[int, int] | None = None
        self._latest_utime: int | None = None
        self._last_sent_s = -np.inf
        self.lcm.subscribe(channels.ADAPTER_STATE, self._handle_state)

    def _handle_state(self, channel: str, data: bytes) -> None:
        """Answer the first state of each 20 ms slot, and resends of it."""
        values = self.bad_input.decode_values(channel, STATE_LAYOUT, data)
        if values is None:
            return
        key = (values[_SEQUENCE], values[_UTIME])
        utime = key[1]
        slot_is_new = self._answered is None or utime // PERIOD_US != self._answered[1] // PERIOD_US
        if slot_is_new or key == self._answered:
            self._answered = key
            self._latest_utime = utime
            self.publish(utime)

    def publish(self, utime: int) -> None:
        """Send the command in force at robot time ``utime`` (us), stamped with it."""
        command, flags = self.timeline.at(utime * 1e-6)
        message = velocity_command_t()
        self._sequence += 1
        message.utime, message.sequence = int(utime), self._sequence
        message.command, message.flags = command.tolist(), int(flags)
        self.lcm.publish(channels.OPERATOR_COMMAND, message.encode())
        self.sent += 1
        self._last_sent_s = time.monotonic()

    def publish_now(self) -> None:
        """Send the command in force now (it changed), stamped with the latest robot time seen."""
        self.publish(self._latest_utime or 0)

    def serve_once(self, timeout_s: float) -> None:
        """Handle the states queued (waiting up to ``timeout_s``), then send a keepalive when one is due."""
        handle_pending(self.lcm, timeout_s)
        if time.monotonic() - self._last_sent_s >= KEEPALIVE_S:
            self.publish_now()

    def serve(self, stop: StopFlag, duration_s: float | None = None) -> None:
        """Handle states and send keepalives until stopped."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop() and (end is None or time.monotonic() < end):
            self.serve_once(KEEPALIVE_S / 2)


def run(*, timeline: str, lcm_url: str, duration_s: float | None = None,
        realtime: RealtimeRequest = RealtimeRequest()) -> int:
    """Load the timeline, self-test and publish until stopped; returns the exit status."""
    try:
        loaded = load_timeline(timeline)
    except (OSError, yaml.YAMLError, TimelineError) as error:
        print(f"operator: {error}", flush=True)
        return 2
    lcm_url = with_receive_buffer(lcm_url, DEFAULT_RECEIVE_BUFFER_BYTES)  # the robot may run faster than real time
    ok, message = multicast_self_test(lcm_url)
    if not ok:
        print(message, flush=True)
        return 2
    stop = StopFlag()
    stop.install()
    publisher = TimelinePublisher(loaded, lcm_url)
    if realtime.wanted:
        try:
            print(f"operator: {apply_realtime(realtime)}", flush=True)  # after the LCM handle: its thread too
        except RealtimeRefused as error:
            print(f"operator: {error}", flush=True)
            return 2
    print(f"operator: timeline {timeline} ({len(loaded.times_s)} entries), LCM {lcm_url}", flush=True)
    publisher.serve(stop, duration_s)
    print(f"operator: sent {publisher.sent} commands; bad messages {publisher.bad_input.by_channel()}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the timeline publisher."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timeline", required=True, help="timeline YAML file")
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML (only its lcm_url is used)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    add_realtime_arguments(parser, OPERATOR_RT_PRIORITY)
    args = parser.parse_args(argv)
    try:
        realtime = request_from_arguments(args.rt_priority, args.cpus)
    except RealtimeRefused as error:
        print(f"operator: {error}", flush=True)
        return 2
    url = resolve_lcm_url_saying(args.lcm_url, load_profile(args.config).lcm_url, "operator_timeline")
    return run(timeline=args.timeline, lcm_url=url, duration_s=args.duration, realtime=realtime)


if __name__ == "__main__":
    sys.exit(main())
