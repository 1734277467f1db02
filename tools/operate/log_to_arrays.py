"""Convert an lcm-logger log into NumPy arrays per channel (NPZ, optionally one CSV per channel).

Every message is identified by its fingerprint and decoded with ``lcm_types.wire``. Each field of
each channel becomes one array named ``<channel>.<field>`` with the message index first, for
example ``adapter_state.command_total`` of shape (N, 3). Each channel also gets ``log_time_s``
(receive time in the log, seconds after the first event) and ``time_s`` (the message's own
``utime`` in seconds). A variable-length array such as ``adapter_tape.delta_u`` is stored as its
first row, ``delta_u_first`` (NaN when empty), the step the robot applies first.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import pathlib
import sys
from typing import Any

import lcm
import numpy as np

from lcm_types import wire

US_PER_S = 1e6
NUMPY_DTYPES = {
    "double": np.float64,
    "float": np.float32,
    "int64_t": np.int64,
    "int32_t": np.int32,
    "int16_t": np.int16,
    "int8_t": np.int8,
    "byte": np.uint8,
    "boolean": np.bool_,
}


@dataclasses.dataclass
class ChannelLog:
    """The decoded messages of one channel and their log receive times (us)."""

    message_type: type | None
    log_utimes: list[int] = dataclasses.field(default_factory=list)
    messages: list[Any] = dataclasses.field(default_factory=list)
    bad_messages: int = 0


def read_log(log_path: pathlib.Path, channels: set[str] | None = None) -> tuple[dict[str, ChannelLog], int]:
    """Decode every event of ``log_path``; return the channels and the first event's utime."""
    logs: dict[str, ChannelLog] = {}
    first_utime = None
    event_log = lcm.EventLog(str(log_path), "r")
    try:
        for event in event_log:
            first_utime = event.timestamp if first_utime is None else first_utime
            if channels is None or event.channel in channels:
                _add_event(logs, event)
    finally:
        event_log.close()
    return logs, first_utime or 0


def _add_event(logs: dict[str, ChannelLog], event: lcm.Event) -> None:
    """Decode one event into its channel's log, typed by the channel's first message."""
    if event.channel not in logs:
        logs[event.channel] = ChannelLog(wire.type_for_data(event.data))
    channel_log = logs[event.channel]
    if channel_log.message_type is None:
        channel_log.bad_messages += 1
        return
    message, _reason = wire.decode_or_none(channel_log.message_type, event.data, require_finite=False)
    if message is None:
        channel_log.bad_messages += 1
        return
    channel_log.log_utimes.append(event.timestamp)
    channel_log.messages.append(message)


def field_arrays(message_type: type, messages: list[Any]) -> dict[str, np.ndarray]:
    """One array per field of ``message_type``, message index first."""
    arrays = {}
    for slot, type_name, dimensions in zip(
        message_type.__slots__, message_type.__typenames__, message_type.__dimensions__
    ):
        dtype = NUMPY_DTYPES.get(type_name)
        if dtype is None:
            continue  # strings and nested types are not numeric arrays
        values = [getattr(message, slot) for message in messages]
        if dimensions and isinstance(dimensions[0], str):
            arrays[f"{slot}_first"] = _first_rows(values, dimensions[1:], dtype)
        else:
            arrays[slot] = np.asarray(values, dtype=dtype).reshape(len(messages), *(dimensions or ()))
    return arrays


def _first_rows(values: list[Any], row_shape: list[Any], dtype: Any) -> np.ndarray:
    """First row of each variable-length array, NaN (or 0 for integers) where it is empty."""
    shape = tuple(int(size) for size in row_shape)
    fill = np.nan if np.issubdtype(dtype, np.floating) else 0
    rows = np.full((len(values), *shape), fill, dtype=dtype)
    for index, value in enumerate(values):
        if len(value):
            rows[index] = value[0]
    return rows


def channel_arrays(channel_log: ChannelLog, first_utime: int) -> dict[str, np.ndarray]:
    """All arrays of one channel, with ``log_time_s`` and ``time_s`` added."""
    arrays = field_arrays(channel_log.message_type, channel_log.messages)
    arrays["log_time_s"] = (np.asarray(channel_log.log_utimes, dtype=np.int64) - first_utime) / US_PER_S
    if "utime" in arrays:
        arrays["time_s"] = arrays["utime"] / US_PER_S
    return arrays


def write_csv(path: pathlib.Path, arrays: dict[str, np.ndarray]) -> None:
    """Write one channel's arrays as CSV, multi-dimensional fields flattened to ``name_i_j``."""
    columns, headers = [], []
    for name, array in arrays.items():
        flat = array.reshape(len(array), -1)
        columns.append(flat)
        suffixes = [""] if array.ndim == 1 else ["_" + "_".join(map(str, i)) for i in np.ndindex(array.shape[1:])]
        headers.extend(name + suffix for suffix in suffixes)
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(headers)
        for row_parts in zip(*columns):
            writer.writerow([value.item() for part in row_parts for value in part])


def convert(
    log_path: pathlib.Path,
    npz_path: pathlib.Path,
    csv_dir: pathlib.Path | None = None,
    channels: set[str] | None = None,
) -> dict[str, ChannelLog]:
    """Write ``npz_path`` (and per-channel CSVs into ``csv_dir``); return the channels read."""
    logs, first_utime = read_log(log_path, channels)
    everything = {}
    for channel, channel_log in sorted(logs.items()):
        if not channel_log.messages:
            continue
        arrays = channel_arrays(channel_log, first_utime)
        everything.update({f"{channel}.{name}": array for name, array in arrays.items()})
        if csv_dir is not None:
            csv_dir.mkdir(parents=True, exist_ok=True)
            write_csv(csv_dir / f"{channel}.csv", arrays)
    with npz_path.open("wb") as stream:  # an open file keeps the name exactly as given
        np.savez(stream, **everything)
    return logs


COMPONENT_LABELS = ("yaw rate (rad/s)", "v_x (m/s)", "v_y (m/s)")


def _velocity_components(arrays: dict[str, np.ndarray], prefix: str) -> np.ndarray | None:
    """Estimated [wz world, vx body, vy body] of the state channel, or None without states."""
    if f"{prefix}.vBody" not in arrays:
        return None
    return np.column_stack([arrays[f"{prefix}.omegaWorld"][:, 2], arrays[f"{prefix}.vBody"][:, :2]])


def _answered_time(arrays: dict[str, np.ndarray], channel: str) -> np.ndarray:
    """Robot time of the state each adapter message answers (its own utime is the laptop's clock)."""
    sequences, times = arrays["adapter_state.sequence"], arrays["adapter_state.time_s"]
    order = np.argsort(sequences)
    index = np.clip(np.searchsorted(sequences[order], arrays[f"{channel}.answers_sequence"]), 0, len(order) - 1)
    return times[order][index]


def plot_run(arrays: dict[str, np.ndarray], path: pathlib.Path) -> None:
    """Command (operator and executed), state estimate, adapter estimate and tape, per component."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    state, tape, status = "adapter_state", "adapter_tape", "adapter_status"
    figure, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    velocity = _velocity_components(arrays, state)
    for index, ax in enumerate(axes):
        if velocity is not None:
            t = arrays[f"{state}.time_s"]
            ax.plot(t, velocity[:, index], lw=0.8, color="tab:orange", label="estimate")
            ax.plot(t, arrays[f"{state}.command_operator"][:, index], "k--", lw=1.2, label="operator command")
            ax.plot(t, arrays[f"{state}.command_total"][:, index], lw=0.8, color="tab:blue", label="executed command")
        if f"{status}.velocity_steady_state" in arrays and velocity is not None:
            ax.plot(_answered_time(arrays, status), arrays[f"{status}.velocity_steady_state"][:, index], lw=0.8,
                    color="tab:green", label="MLP steady state")
        if f"{tape}.delta_u_first" in arrays:
            ax.plot(arrays[f"{tape}.answers_utime"] / US_PER_S, arrays[f"{tape}.delta_u_first"][:, index], lw=0.8,
                    color="tab:red", label="tape, first step")
        ax.set_ylabel(COMPONENT_LABELS[index])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1].set_xlabel("robot time (s)")
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def run(*, log_path: pathlib.Path, npz_path: pathlib.Path, csv_dir: pathlib.Path | None, channels: list[str] | None,
        plot_path: pathlib.Path | None = None) -> int:
    """Convert one log, print one line per channel, and plot it when asked."""
    logs = convert(log_path, npz_path, csv_dir, set(channels) if channels else None)
    if plot_path is not None:
        with np.load(npz_path) as stored:
            plot_run(dict(stored), plot_path)
        print(f"wrote {plot_path}")
    for channel, channel_log in sorted(logs.items()):
        type_name = channel_log.message_type.__name__ if channel_log.message_type else "unknown type"
        print(f"{channel}: {len(channel_log.messages)} x {type_name}, {channel_log.bad_messages} skipped")
    print(f"wrote {npz_path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and convert the log."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=pathlib.Path, help="lcm-logger log file")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="NPZ path (default: LOG.npz)")
    parser.add_argument("--csv-dir", type=pathlib.Path, default=None, help="also write CHANNEL.csv files here")
    parser.add_argument("--channel", action="append", default=None, help="only this channel (repeatable)")
    parser.add_argument("--plot", type=pathlib.Path, default=None, help="PNG of command, estimate and tape")
    args = parser.parse_args(argv)
    if not args.log.is_file():
        parser.error(f"{args.log}: no such log file")
    return run(
        log_path=args.log,
        npz_path=args.out or args.log.with_name(args.log.name + ".npz"),
        csv_dir=args.csv_dir,
        channels=args.channel,
        plot_path=args.plot,
    )


if __name__ == "__main__":
    sys.exit(main())
