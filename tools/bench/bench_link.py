"""Benchmark of the link emulator's own cost: the latency it adds with zero faults.

    python -m tools.bench.bench_link [--count 400]

A bare 330-byte message goes to an echoing child process and back (``tools.bench.bench_lcm``'s
ping-pong), once directly on one URL and once through ``tools.operate.link_emulator`` (pinger on the
robot side, echo on the adapter side, no faults), interleaved in rounds. ``run()`` returns
``link_emulator_added_latency_ms_p50``: half the difference of the median round trips, i.e. the
one-way latency the relay adds; plus both medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import lcm

from tools.bench.bench_lcm import (ENVIRONMENT, PONG_CHANNEL, REPO_ROOT, STARTUP_TIMEOUT_S, BenchError, _private_url,
                             ping_round_trips)
from tools.operate.link_emulator import READY_LINE, adapter_side_url
from tools.operate.process_group import ProcessGroup, python_module, wait_for_line

ROUNDS = 4  # direct and relayed batches alternate this many times


def _subscribed(url: str) -> tuple[lcm.LCM, list[float]]:
    """A handle on ``url`` noting the arrival time of each pong."""
    handle = lcm.LCM(url)
    pongs: list[float] = []
    handle.subscribe(PONG_CHANNEL, lambda _channel, _data: pongs.append(time.perf_counter()))
    return handle, pongs


def run(count: int = 400) -> dict:
    """Median round trips direct and through the emulator, and the added one-way latency."""
    direct_url, robot_url = _private_url(), _private_url()
    adapter_url = adapter_side_url(robot_url)
    with ProcessGroup(cwd=REPO_ROOT, env=ENVIRONMENT) as group:
        direct_echo = group.start("echo", python_module("tools.bench.bench_lcm", "--echo", direct_url))
        relayed_echo = group.start("echo_b", python_module("tools.bench.bench_lcm", "--echo", adapter_url))
        link = group.start("link", python_module("tools.operate.link_emulator", "--robot-url", robot_url,
                                                 "--adapter-url", adapter_url))
        for child, line in ((direct_echo, "echoing"), (relayed_echo, "echoing"), (link, READY_LINE)):
            if not wait_for_line(child, line, STARTUP_TIMEOUT_S):
                raise BenchError(f"{child.name} did not start:\n{child.output[-2000:]}")
        direct, relayed = _subscribed(direct_url), _subscribed(robot_url)
        direct_ms, relayed_ms = [], []
        for _ in range(ROUNDS):
            direct_ms += ping_round_trips(*direct, count // ROUNDS)
            relayed_ms += ping_round_trips(*relayed, count // ROUNDS)
    if not direct_ms or not relayed_ms:
        raise BenchError("no ping-pong came back")
    direct_p50, relayed_p50 = statistics.median(direct_ms), statistics.median(relayed_ms)
    return {"link_emulator_added_latency_ms_p50": round((relayed_p50 - direct_p50) / 2.0, 4),
            "link_pingpong_direct_ms_p50": round(direct_p50, 4), "link_pingpong_relayed_ms_p50": round(relayed_p50, 4),
            "link_pingpong_lost": 2 * (count // ROUNDS) * ROUNDS - len(direct_ms) - len(relayed_ms)}


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, measure and print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=400)
    args = parser.parse_args(argv)
    try:
        print(json.dumps(run(args.count), indent=2))
    except BenchError as error:
        print(f"bench_link: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
