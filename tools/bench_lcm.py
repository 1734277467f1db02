"""LCM benchmarks of the two-process stack: round trip, adapter period jitter, lockstep speed.

    python -m tools.bench_lcm [--realtime-s 8] [--lockstep-s 10] [--repeats 1]

``run()`` returns
- ``lcm_roundtrip_ms_p50`` / ``_p99``: robot publishes a state, the adapter's tape answering it is
  received by the robot (real-time mode, robot and adapter processes, passthrough policy);
- ``adapter_period_jitter_ms_p99``: |interval between the adapter's tapes - 20 ms|, same run;
- ``lockstep_realtime_factor``: robot time / wall time of a lockstep run (full controller);
plus ``lcm_pingpong_ms_p50``, the round trip of a bare message to an echoing process (what LCM
itself costs here), and a few counters that say whether the runs were healthy. With ``repeats`` > 1 each figure is
the median over the repeats. The VM this runs on stalls at random, so the medians are the
figures to quote; p99 values measure the host as much as the code.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import statistics
import sys
import time
from typing import Any

import lcm

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from lcm_types.receiving import handle_pending
from robot_sim.pacing import DeadlinePacer
from common.lcm_url import multicast_self_test
from tools.process_group import ProcessGroup, python_module, wait_for_line
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
TIMELINE = str(REPO_ROOT / "config" / "timelines" / "forward_1ms.yaml")
STARTUP_TIMEOUT_S = 60.0
WALL_TIMEOUT_FACTOR = 10.0  # a run may take this many times its robot time (plus start-up) before giving up
PING_CHANNEL, PONG_CHANNEL = "BENCH_PING", "BENCH_PONG"
PING_BYTES = 330  # the size of a robot_state_t
PING_COUNT = 400
PING_SPACING_S = 0.002
PING_TIMEOUT_S = 0.1
ECHO_LIFETIME_S = 60.0  # the echo child stops by itself if nobody stops it
ENVIRONMENT = {**os.environ, **SINGLE_THREAD_ENVIRONMENT}
CONTROL_PERIOD_S = 0.002  # the robot's 500 Hz tick
FLOOR_MAX_CATCH_UP_TICKS = 10  # as RobotLoopConfig.max_catch_up_ticks


class BenchError(RuntimeError):
    """A benchmark run did not finish or did not report."""


def _private_url() -> str:
    """A ttl=0 URL on a port of its own, so other traffic on the host does not mix in."""
    return f"udpm://239.255.76.67:{random.SystemRandom().randrange(20_000, 60_000)}?ttl=0"


def _two_process_run(mode: str, duration_s: float, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Robot (``mode``) + adapter + timeline; returns (robot summary, adapter summary)."""
    url = _private_url()
    with ProcessGroup(cwd=REPO_ROOT, env=ENVIRONMENT) as group:
        adapter = group.start("adapter", python_module("adapter.adapter_process", "--lcm-url", url))
        group.start("operator", python_module("tools.operator_timeline", "--lcm-url", url, "--timeline", TIMELINE))
        if not wait_for_line(adapter, "waiting for robot states", STARTUP_TIMEOUT_S):
            raise BenchError(f"adapter did not start:\n{adapter.output[-2000:]}")
        robot = group.start("robot", python_module("robot_sim.robot_process", "--lcm-url", url, "--mode", mode,
                                                   "--duration", str(duration_s), "--seed", str(seed)))
        code = robot.wait(STARTUP_TIMEOUT_S + WALL_TIMEOUT_FACTOR * duration_s)
        group.stop_all()
    robot_summary, adapter_summary = parse_robot_summary(robot.output), parse_adapter_summary(adapter.output)
    if code != 0 or robot_summary is None or adapter_summary is None:
        raise BenchError(f"{mode} run failed (status {code}):\n{robot.output[-2000:]}\n{adapter.output[-2000:]}")
    return robot_summary, adapter_summary


def _echo(url: str, duration_s: float) -> int:
    """Echo every PING_CHANNEL message on PONG_CHANNEL for ``duration_s`` (the ping-pong child)."""
    handle = lcm.LCM(url)
    handle.subscribe(PING_CHANNEL, lambda _channel, data: handle.publish(PONG_CHANNEL, data))
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        handle_pending(handle, 0.1)
    return 0


def lcm_pingpong_ms(count: int = PING_COUNT) -> list[float]:
    """Round trips of a bare 330-byte LCM message to an echoing child process, ms (the floor of the stack's)."""
    url = _private_url()
    handle = lcm.LCM(url)
    pongs: list[float] = []
    handle.subscribe(PONG_CHANNEL, lambda _channel, _data: pongs.append(time.perf_counter()))
    with ProcessGroup(cwd=REPO_ROOT, env=ENVIRONMENT) as group:
        echo = group.start("echo", python_module("tools.bench_lcm", "--echo", url))
        if not wait_for_line(echo, "echoing", STARTUP_TIMEOUT_S):
            raise BenchError(f"echo child did not start:\n{echo.output[-2000:]}")
        return ping_round_trips(handle, pongs, count)


def ping_round_trips(handle: lcm.LCM, pongs: list[float], count: int) -> list[float]:
    """``count`` ping-pongs of a bare 330-byte message on ``handle`` (``pongs`` collects replies), ms."""
    payload = bytes(PING_BYTES)
    round_trips = []
    for _ in range(count):
        pongs.clear()
        sent = time.perf_counter()
        handle.publish(PING_CHANNEL, payload)
        handle_pending(handle, PING_TIMEOUT_S)
        if pongs:
            round_trips.append((pongs[0] - sent) * 1000.0)
        time.sleep(PING_SPACING_S)
    return round_trips


def empty_tick_overruns_per_s(duration_s: float, period_s: float = CONTROL_PERIOD_S) -> tuple[float, float]:
    """Overruns and late events per second of the robot's pacer around an empty tick: the host's own floor.

    The same `DeadlinePacer` and the same wait (select on an LCM handle until the next deadline)
    as the robot loop in real-time mode, with nothing to compute.
    """
    handle = lcm.LCM(_private_url())
    pacer = DeadlinePacer(period_s, FLOOR_MAX_CATCH_UP_TICKS)
    pacer.start(time.monotonic())
    for _ in range(round(duration_s / period_s)):
        start_next_s, _ = pacer.finish_tick(time.monotonic())
        handle_pending(handle, 0.0)
        while (remaining_s := start_next_s - time.monotonic()) > 0.0:
            handle_pending(handle, remaining_s)
    return pacer.stats.overruns / duration_s, pacer.stats.late_events / duration_s


def _median(values: list[float | None]) -> float | None:
    """Median of the values that are not None."""
    present = [v for v in values if v is not None]
    return round(statistics.median(present), 4) if present else None


def run(realtime_s: float = 60.0, lockstep_s: float = 10.0, repeats: int = 1, seed: int = 0) -> dict[str, Any]:
    """Measure the LCM figures (medians over ``repeats`` runs of each kind)."""
    ok, message = multicast_self_test(_private_url())
    if not ok:
        raise BenchError(message)
    pingpong = [statistics.median(lcm_pingpong_ms()) for _ in range(repeats)]
    realtime = [_two_process_run("realtime", realtime_s, seed) for _ in range(repeats)]
    floor = [empty_tick_overruns_per_s(realtime_s) for _ in range(repeats)]
    lockstep = [_two_process_run("lockstep", lockstep_s, seed) for _ in range(repeats)]
    return {
        "lcm_pingpong_ms_p50": _median(pingpong),
        "lcm_roundtrip_ms_p50": _median([robot["roundtrip_ms_p50"] for robot, _ in realtime]),
        "lcm_roundtrip_ms_p99": _median([robot["roundtrip_ms_p99"] for robot, _ in realtime]),
        "adapter_period_jitter_ms_p99": _median([adapter["period_jitter_ms_p99"] for _, adapter in realtime]),
        "adapter_period_jitter_ms_p50": _median([adapter["period_jitter_ms_p50"] for _, adapter in realtime]),
        "adapter_tick_ms_p50": _median([adapter["tick_ms_p50"] for _, adapter in realtime]),
        "realtime_overruns_per_s": _median([robot["overruns"] / robot["robot_time_s"] for robot, _ in realtime]),
        "realtime_overruns_per_s_floor": _median([overruns for overruns, _ in floor]),
        "realtime_late_events_per_s": _median([robot["late_events"] / robot["robot_time_s"] for robot, _ in realtime]),
        "realtime_late_events_per_s_floor": _median([events for _, events in floor]),
        "realtime_runtime_overruns": sum(robot["runtime_overruns"] for robot, _ in realtime),
        "realtime_worst_tick_runtime_ms": max(robot["worst_tick_runtime_ms"] for robot, _ in realtime),
        "realtime_run_s": realtime_s,
        "lockstep_realtime_factor": _median([robot["realtime_factor"] for robot, _ in lockstep]),
        "lockstep_misses": sum(robot["misses"] for robot, _ in lockstep),
        "lockstep_resends": sum(robot["resends"] for robot, _ in lockstep),
    }


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the benchmarks and print them as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realtime-s", type=float, default=60.0, help="robot time of the real-time run, s")
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="robot time of the lockstep run, s")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--echo", metavar="URL", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        print("echoing", flush=True)
        return _echo(args.echo, ECHO_LIFETIME_S)
    try:
        results = run(args.realtime_s, args.lockstep_s, args.repeats, args.seed)
    except BenchError as error:
        print(f"bench_lcm: {error}", file=sys.stderr)
        return 1
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
