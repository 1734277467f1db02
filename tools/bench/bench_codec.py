"""Bench section: the 500 Hz state's encode (robot) and decode (adapter, operator), old path against new.

Old: the lcm-gen class field by field (``state_message(...).encode()``; ``BadInputLog.decode`` then
``decode_state``). New: one precompiled struct (``encode_state``; ``decode_values`` then
``state_from_values``). Both run on the same simulated states, interleaved in blocks, so machine
noise hits them alike; the figures are medians of per-message times and the ratio of the totals.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from adapter.lcm_bridge import STATE_LAYOUT, decode_state, state_from_values
from lcm_types.cheetah_lcm import robot_state_t
from lcm_types.receiving import BadInputLog
from robot_sim.command_mux import CommandMux
from robot_sim.lcm_bridge import ClockMode, encode_state, state_flags, state_message
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

STATES = 500
BLOCKS = 20
CHANNEL = "adapter_state"


def _states() -> list:
    """Simulated states of a turning trot, with their playback, for realistic values."""
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    mux, command, states = CommandMux(), np.array([0.3, 1.0, 0.1]), []
    for tick in range(STATES):
        playback = mux.command(command, tick * 2000)
        states.append((sim.step(command, playback.delta_u), tick, playback))
    return states


def _time_each(function, items) -> list[float]:
    times = []
    for item in items:
        start = time.perf_counter()
        function(item)
        times.append(time.perf_counter() - start)
    return times


def run() -> dict:
    """Median microseconds per message of each path, and old/new ratios."""
    states = _states()
    flags = state_flags(states[0][2])

    def encode_old(item):
        state, tick, playback = item
        return state_message(state, tick * 2000, tick, playback, ClockMode.REALTIME, flags).encode()

    def encode_new(item):
        state, tick, playback = item
        return encode_state(state, tick * 2000, tick, playback, ClockMode.REALTIME, flags).data

    datas = [encode_new(item) for item in states]
    log = BadInputLog()

    def decode_old(data):
        return decode_state(log.decode(CHANNEL, robot_state_t, data))

    def decode_new(data):
        return state_from_values(log.decode_values(CHANNEL, STATE_LAYOUT, data))

    times = {name: [] for name in ("encode_old", "encode_new", "decode_old", "decode_new")}
    for _ in range(BLOCKS):
        times["encode_old"] += _time_each(encode_old, states)
        times["encode_new"] += _time_each(encode_new, states)
        times["decode_old"] += _time_each(decode_old, datas)
        times["decode_new"] += _time_each(decode_new, datas)
    median_us = {name: statistics.median(values) * 1e6 for name, values in times.items()}
    return {
        "state_encode_us_p50_generated": round(median_us["encode_old"], 2),
        "state_encode_us_p50_struct": round(median_us["encode_new"], 2),
        "state_encode_speedup": round(sum(times["encode_old"]) / sum(times["encode_new"]), 2),
        "state_decode_us_p50_generated": round(median_us["decode_old"], 2),
        "state_decode_us_p50_struct": round(median_us["decode_new"], 2),
        "state_decode_speedup": round(sum(times["decode_old"]) / sum(times["decode_new"]), 2),
    }


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:32s} {value}")
