"""Offline replay: run a policy over a recorded LCM log's states and operator commands, as fast as possible.

The log's events are handed one at a time, in log order, to the very ``AdapterLoop`` and
``AdapterLink`` decode path that serve live runs; only the LCM handle is replaced by
``LogReplayHandle``, which reads the log and keeps what the loop publishes instead of sending it
(nothing goes on the network). The policy's operator command u is the one each robot_state_t
carries (``command_operator``), live and offline. The ``operator_command`` channel adds the
operator's switches and, for a lockstep log, the synchronisation: when the log has it, the loop
runs with ``sync_operator`` and a lockstep state reads on in the log until the operator command
stamped with its robot time, as a lockstep adapter started with ``--sync-operator`` waits for it,
so the tapes of a log recorded from such a run are those of the live run. A log without it (the
demo logs only ``adapter_state`` and ``ground_truth``) is replayed without that wait, with the
switches off, and the replay says so in one line; it warns when it answers fewer states than
the log's robot time spans (``adapter.offline_survey``). The recorded run's own tapes and statuses
are left out of the output; every other channel of the log is kept, so the output log reads like
a live run of the new policy (``tools.operate.log_to_arrays`` and ``tools.operate.render`` take it as it is).
"""

from __future__ import annotations

import dataclasses
import pathlib
import urllib.parse
from collections.abc import Callable, Iterator
from typing import Any

import lcm
import numpy as np

from adapter.adapter_loop import AdapterLoop, AdapterLoopConfig
from adapter.adapter_stats import AdapterStats
from adapter.answering import Arrival
from adapter.lcm_bridge import AdapterLink
from adapter.offline_survey import LogContents, source_line, survey, tick_warning
from adapter.policy import Policy
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t

ANSWER_CHANNELS = (channels.ADAPTER_TAPE, channels.ADAPTER_STATUS)  # replaced by the replay's own
NO_OPERATOR_TIMEOUT_S = 1e9  # a lockstep state waits for its operator command however long the log reads on
NEVER_S = float("inf")  # no WAITING keepalive statuses: a log has no idle wall time
US_PER_S = 1e6
COMPONENT_LABELS = ("yaw rate (rad/s)", "v_x (m/s)", "v_y (m/s)")
LOG_REPLAY_POINTER = ("the adapter cannot answer states read from a log file ({url}); run a policy over a log with "
                      "`python -m adapter.adapter_process --offline LOG --policy NAME`, or play the log to a live "
                      "adapter with `lcm-logplayer LOG` and the default --lcm-url")


def log_url_refusal(url: str) -> str | None:
    """The one-line pointer to --offline or lcm-logplayer for a ``file://`` LCM URL, else None."""
    if urllib.parse.urlparse(url).scheme != "file":
        return None
    return LOG_REPLAY_POINTER.format(url=url)


@dataclasses.dataclass(frozen=True)
class LoggedEvent:
    """One event of the output log: log time (us), channel and bytes."""

    timestamp: int
    channel: str
    data: bytes


class LogReplayHandle:
    """Stands in for ``lcm.LCM``: delivers a log's events one by one and keeps what is published."""

    def __init__(self, events: Iterator[Any]):
        self._events = events
        self._subscribers: dict[str, list[Callable[[str, bytes], None]]] = {}
        self.output: list[LoggedEvent] = []
        self.exhausted = False
        self.events_read = 0
        self._timestamp = 0

    def subscribe(self, channel: str, callback: Callable[[str, bytes], None]) -> tuple[str, Callable]:
        """Call ``callback(channel, data)`` for each logged event on ``channel`` (an exact name)."""
        self._subscribers.setdefault(channel, []).append(callback)
        return channel, callback

    def unsubscribe(self, subscription: tuple[str, Callable]) -> None:
        """Undo one ``subscribe``."""
        channel, callback = subscription
        self._subscribers[channel].remove(callback)

    def publish(self, channel: str, data: bytes) -> None:
        """Keep ``data`` for the output, stamped with the log time of the event being handled."""
        self.output.append(LoggedEvent(self._timestamp, channel, bytes(data)))

    def deliver_next(self) -> int:
        """Hand the next logged event to its subscribers; 0 once the log is exhausted."""
        event = next(self._events, None)
        if event is None:
            self.exhausted = True
            return 0
        self.events_read += 1
        self._timestamp = event.timestamp
        if event.channel not in ANSWER_CHANNELS:
            self.output.append(LoggedEvent(event.timestamp, event.channel, bytes(event.data)))
        for callback in list(self._subscribers.get(event.channel, ())):
            callback(event.channel, event.data)
        return 1


class OfflineLink(AdapterLink):
    """The adapter's LCM edge over a ``LogReplayHandle``: each ``handle`` reads one logged event."""

    def handle(self, timeout_s: float = 0.0) -> int:
        """Deliver the next logged event (the timeout is meaningless offline)."""
        return self.lcm.deliver_next()


@dataclasses.dataclass
class Replay:
    """What an offline run produced."""

    output: list[LoggedEvent]
    stats: AdapterStats
    events_read: int
    contents: LogContents | None = None

    def messages(self, channel: str, message_type: type) -> list[Any]:
        """The decoded output messages on ``channel``."""
        return [message_type.decode(event.data) for event in self.output if event.channel == channel]


def replay(log_path: str | pathlib.Path, policy: Policy, config: AdapterLoopConfig,
           log: Callable[[str], None] = print) -> Replay:
    """Run ``policy`` over every state (and operator command, when logged) of the log at ``log_path``."""
    contents = survey(log_path, config.period_s)
    if not contents.states:
        raise ValueError(f"no robot states on '{channels.ADAPTER_STATE}' (the log holds "
                         f"{', '.join(sorted(contents.channel_counts)) or 'nothing'}); log that channel")
    log(source_line(log_path, contents))
    event_log = lcm.EventLog(str(log_path), "r")
    try:
        handle = LogReplayHandle(iter(event_log))
        offline_config = dataclasses.replace(config, operator_sync_timeout_s=NO_OPERATOR_TIMEOUT_S,
                                             waiting_status_period_s=NEVER_S)
        loop = AdapterLoop(policy, lambda **callbacks: OfflineLink("", lcm_handle=handle, **callbacks),
                           offline_config, sync_operator=contents.operator_commands > 0,
                           stop_requested=lambda: handle.exhausted, log=log)
        stats = loop.run(None)
    finally:
        event_log.close()
    warning = tick_warning(stats.arrivals[Arrival.NEW_TICK] + stats.arrivals[Arrival.RESTART], contents)
    if warning is not None:
        log(warning)
    return Replay(handle.output, stats, handle.events_read, contents)


def write_log(result: Replay, path: pathlib.Path) -> None:
    """The output events as an LCM log (lcm-logger's format)."""
    out = lcm.EventLog(str(path), "w", overwrite=True)
    try:
        for event in result.output:
            out.write_event(event.timestamp, event.channel, event.data)
    finally:
        out.close()


def answer_arrays(result: Replay) -> dict[str, np.ndarray]:
    """Tapes and statuses of the replay as arrays, one row per answered state (repeats once), joined on it."""
    tapes = list({tape.sequence: tape for tape in result.messages(channels.ADAPTER_TAPE, command_tape_t)}.values())
    statuses = {status.answers_sequence: status for status in result.messages(channels.ADAPTER_STATUS,
                                                                              adapter_status_t)}
    steps = max((tape.num_steps for tape in tapes), default=0)
    delta_u = np.full((len(tapes), steps, command_tape_t.COMMAND_SIZE), np.nan)
    for row, tape in enumerate(tapes):
        delta_u[row, :tape.num_steps] = tape.delta_u
    answered = [statuses[tape.answers_sequence] for tape in tapes]
    return {
        "answers_sequence": np.array([tape.answers_sequence for tape in tapes], dtype=np.int64),
        "time_s": np.array([tape.answers_utime / US_PER_S for tape in tapes]),
        "tape_sequence": np.array([tape.sequence for tape in tapes], dtype=np.int64),
        "tape_policy": np.array([tape.policy for tape in tapes], dtype=np.int8),
        "delta_u": delta_u,
        "velocity_steady_state": np.array([s.velocity_steady_state for s in answered]).reshape(-1, 3),
        "velocity_measured": np.array([s.velocity_measured for s in answered]).reshape(-1, 3),
        "error": np.array([s.error for s in answered]).reshape(-1, 3),
        "mode": np.array([s.mode for s in answered], dtype=np.int8),
        "flags": np.array([s.flags for s in answered], dtype=np.int32),
    }


def write_npz(result: Replay, path: pathlib.Path) -> None:
    """The tapes and statuses as one NPZ (``answer_arrays``)."""
    np.savez_compressed(path, **answer_arrays(result))


def plot(result: Replay, path: pathlib.Path) -> None:
    """PNG of the state estimate v, the MLP's v_ss estimate and the tape's first step, on robot time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arrays = answer_arrays(result)
    states = result.messages(channels.ADAPTER_STATE, robot_state_t)
    state_time = np.array([state.utime / US_PER_S for state in states])
    velocity = np.array([[state.omegaWorld[2], state.vBody[0], state.vBody[1]] for state in states]).reshape(-1, 3)
    figure, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for index, ax in enumerate(axes):
        ax.plot(state_time, velocity[:, index], lw=0.8, color="tab:orange", label="v (state estimate)")
        ax.plot(arrays["time_s"], arrays["velocity_steady_state"][:, index], lw=1.0, color="tab:green",
                label="v_ss estimate (MLP)")
        if arrays["delta_u"].shape[1]:
            ax.step(arrays["time_s"], arrays["delta_u"][:, 0, index], where="post", lw=0.8, color="tab:red",
                    label="tape, first step")
        ax.set_ylabel(COMPONENT_LABELS[index])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[0].set_title("offline replay")
    axes[-1].set_xlabel("robot time (s)")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
