"""Random bytes, truncated messages and messages of another type on every channel the robot and the
adapter listen to are counted by the receiver, which keeps running."""

from __future__ import annotations

import threading
import time

import numpy as np

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from lcm_process_support import (StateWatcher, adapter_argv, flood, private_url, process_group, require_multicast,
                                 robot_argv)
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t, velocity_command_t
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.operate.process_group import wait_for_line

DURATION_S = 6.0
COPIES = 3  # each bad packet is sent this often; UDP may drop one on a stalled VM
WALL_TIMEOUT_S = 120.0
LISTENED = {  # channel -> the type its receiver expects
    channels.OPERATOR_COMMAND: velocity_command_t,
    channels.ADAPTER_TAPE: command_tape_t,
    channels.ADAPTER_STATE: robot_state_t,
}
KINDS = ("unknown_type", "truncated", "wrong_type")


def bad_packets(expected: type) -> dict[str, bytes]:
    """One packet of each kind for a channel carrying ``expected``."""
    good = expected().encode()
    return {"unknown_type": np.random.default_rng(1).bytes(48), "truncated": good[: len(good) - 5],
            "wrong_type": adapter_status_t().encode()}


def out_of_limit_tape() -> bytes:
    """A well-formed tape whose delta_u is far beyond the robot's limit."""
    tape = command_tape_t()
    tape.step_s, tape.num_steps, tape.delta_u = 0.02, 2, [[0.0, 5.0, 0.0], [0.0, 5.0, 0.0]]
    return tape.encode()


def _inject(watcher: StateWatcher) -> None:
    for _ in range(COPIES):
        for channel, expected in LISTENED.items():
            for data in bad_packets(expected).values():
                watcher.publish(channel, data)
        watcher.publish(channels.ADAPTER_TAPE, out_of_limit_tape())
        time.sleep(0.05)


def _within(count: int) -> bool:
    return 1 <= count <= COPIES


def test_bad_packets_are_counted_and_both_processes_keep_running() -> None:
    url = private_url()
    require_multicast(url)
    watcher = StateWatcher(url)
    try:
        with process_group() as group:
            adapter = group.start("adapter", adapter_argv(url))
            robot = group.start("robot", robot_argv(url, "lockstep", DURATION_S))
            deadline = time.monotonic() + WALL_TIMEOUT_S
            while watcher.latest_time_s < 1.0 and time.monotonic() < deadline and robot.returncode is None:
                time.sleep(0.05)
            _inject(watcher)
            robot_code = robot.wait(WALL_TIMEOUT_S)
            adapter_code = adapter.stop()
    finally:
        watcher.close()
    robot_summary = parse_robot_summary(robot.output)
    adapter_summary = parse_adapter_summary(adapter.output)
    assert robot_code == 0 and robot_summary is not None, robot.output[-3000:]
    assert adapter_code == 0 and adapter_summary is not None, adapter.output[-3000:]
    assert robot_summary["ticks"] == round(DURATION_S / 0.002) and not robot_summary["fell"]
    assert robot_summary["misses"] == 0, robot_summary
    robot_bad = robot_summary["bad_messages"]
    for channel in (channels.OPERATOR_COMMAND, channels.ADAPTER_TAPE):
        assert all(_within(robot_bad[channel].get(kind, 0)) for kind in KINDS), robot_bad
    assert _within(robot_bad[channels.ADAPTER_TAPE].get("rejected_beyond_limit", 0)), robot_bad
    adapter_bad = adapter_summary["bad_messages"]
    for channel in (channels.ADAPTER_STATE, channels.OPERATOR_COMMAND):
        assert all(_within(adapter_bad[channel].get(kind, 0)) for kind in KINDS), adapter_bad
    assert adapter_summary["ticks"] == robot_summary["lockstep_points"]
    assert wait_for_line(robot, "bad message on operator_command", 0.0)


FLOOD_RATE_HZ = 2000.0
FLOOD_S = 3.0
FLOOD_DURATION_S = 6.0  # robot time of the flood run (realtime); the flood starts at 1 s


def test_garbage_flood_at_2_khz_on_every_channel_is_counted_and_nothing_crashes() -> None:
    """Random bytes at 2 kHz spread over all five channels while robot and adapter run in real time."""
    url = private_url()
    require_multicast(url)
    watcher = StateWatcher(url)
    sent: list[int] = []
    try:
        with process_group() as group:
            adapter = group.start("adapter", adapter_argv(url))
            assert wait_for_line(adapter, "waiting for robot states", 30.0), adapter.output
            robot = group.start("robot", robot_argv(url, "realtime", FLOOD_DURATION_S))
            deadline = time.monotonic() + WALL_TIMEOUT_S
            while watcher.latest_time_s < 1.0 and time.monotonic() < deadline and robot.returncode is None:
                time.sleep(0.05)
            flooder = threading.Thread(target=lambda: sent.append(flood(url, channels.ALL_CHANNELS, FLOOD_RATE_HZ,
                                                                        FLOOD_S)))
            flooder.start()
            flooder.join(FLOOD_S + 10.0)
            robot_code = robot.wait(WALL_TIMEOUT_S)
            adapter_code = adapter.stop()
    finally:
        watcher.close()
    robot_summary, adapter_summary = parse_robot_summary(robot.output), parse_adapter_summary(adapter.output)
    assert robot_code == 0 and robot_summary is not None and not robot_summary["fell"], robot.output[-3000:]
    assert adapter_code == 0 and adapter_summary is not None, adapter.output[-3000:]
    assert robot_summary["ticks"] == round(FLOOD_DURATION_S / 0.002)
    per_channel = sent[0] // len(channels.ALL_CHANNELS)
    robot_bad = {c: sum(robot_summary["bad_messages"].get(c, {}).values())
                 for c in (channels.OPERATOR_COMMAND, channels.ADAPTER_TAPE)}
    adapter_bad = {c: sum(adapter_summary["bad_messages"].get(c, {}).values())
                   for c in (channels.ADAPTER_STATE, channels.OPERATOR_COMMAND)}
    print(f"flood: {sent[0]} packets ({per_channel} per channel); robot counted {robot_bad}, adapter {adapter_bad}; "
          f"robot overruns {robot_summary['overruns']}, tapes accepted {robot_summary['tapes_accepted']}")
    for counted in (*robot_bad.values(), *adapter_bad.values()):
        assert 0.9 * per_channel <= counted <= per_channel + 1  # UDP may lose a few on a loaded host
    assert robot_summary["tapes_accepted"] > 0.6 * FLOOD_DURATION_S / 0.02  # the adapter kept answering
