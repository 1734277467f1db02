"""LCM benchmarks of the two-process stack: round trip, adapter period jitter, lockstep speed.

    python -m tools.bench.bench_lcm [--realtime-s 8] [--lockstep-s 10] [--repeats 1] [--lockstep-repeats 3] [--no-rt]

``run()`` returns
- ``lcm_roundtrip_ms_p50`` / ``_p99``: robot publishes a state, the adapter's tape answering it is
  received by the robot (real-time mode, robot and adapter processes, passthrough policy);
- ``realtime_overruns_per_s`` (and late events, runtime overruns) of that run, and
  ``realtime_overruns_per_s_floor``: the robot's pacer around an empty tick, same scheduling;
- ``adapter_period_jitter_ms_p99``: |interval between the adapter's tapes - 20 ms|, same run;
- ``lockstep_realtime_factor``: robot time / wall time of a lockstep run (full controller), under the
  same two schedulings as the real-time figures, the median of ``lockstep_runs`` runs of each;
plus ``lcm_pingpong_ms_p50``, the round trip of a bare message to an echoing process (what LCM
itself costs here), and a few counters that say whether the runs were healthy.

The real-time figures come from two runs, interleaved: robot and adapter under ``SCHED_FIFO``
and pinned to a CPU each (``REALTIME_SCHEDULING``, as a robot controller runs; the headline keys),
and under the ordinary scheduler (the same keys ending in ``_without_rt``). ``realtime_scheduling``
says which the headline is: where the OS refuses real-time scheduling, or with ``--no-rt``, the
headline is the ordinary run and no ``_without_rt`` keys are written. With ``repeats`` > 1 each figure is
the median over the repeats. The VM this runs on stalls at random, so the medians are the
figures to quote; p99 values measure the host as much as the code.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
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
from common.realtime import (ADAPTER_RT_PRIORITY, ROBOT_RT_PRIORITY, RealtimeRefused, apply_realtime,
                             request_from_arguments, two_process_options)
from tools.operate.process_group import ProcessGroup, python_module, wait_for_line
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT
from common.lcm_url import private_udpm_url

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
TIMELINE = str(REPO_ROOT / "config" / "timelines" / "forward_1ms.yaml")
STARTUP_TIMEOUT_S = 60.0
# Lockstep runs of each scheduling (median): one 10 s run reads 5.8x to 9.4x real time with the same
# code within an hour on this host, as its speed swings
LOCKSTEP_REPEATS = 3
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
# (robot options, adapter options) of the real-time scheduling the headline figures use: the processes'
# own --rt-priority defaults, robot on the last CPU, adapter on the first (as tools.operate.launch --realtime-scheduling)
REALTIME_SCHEDULING = two_process_options(ROBOT_RT_PRIORITY, ADAPTER_RT_PRIORITY)
ROBOT_CPU, ADAPTER_CPU = REALTIME_SCHEDULING[0][-1], REALTIME_SCHEDULING[1][-1]
ORDINARY_SCHEDULING: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())


class BenchError(RuntimeError):
    """A benchmark run did not finish or did not report."""


def _private_url() -> str:
    """A ttl=0 URL on a port of its own, so other traffic on the host does not mix in."""
    return private_udpm_url()


def _two_process_run(mode: str, duration_s: float, seed: int,
                     scheduling: tuple[tuple[str, ...], tuple[str, ...]] = ORDINARY_SCHEDULING,
                     adapter_args: tuple[str, ...] = (), root: str | pathlib.Path = REPO_ROOT,
                     ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Robot (``mode``) + adapter (passthrough unless ``adapter_args`` say) + timeline, with (robot, adapter)
    scheduling options, all three from the checkout at ``root``; returns their summaries."""
    url = _private_url()
    robot_options, adapter_options = scheduling
    with ProcessGroup(cwd=root, env=ENVIRONMENT) as group:
        adapter = group.start("adapter", python_module("adapter.adapter_process", "--lcm-url", url, *adapter_options,
                                                       *adapter_args))
        group.start("operator", python_module("tools.operate.operator_timeline", "--lcm-url", url, "--timeline", TIMELINE))
        if not wait_for_line(adapter, "waiting for robot states", STARTUP_TIMEOUT_S):
            raise BenchError(f"adapter did not start:\n{adapter.output[-2000:]}")
        robot = group.start("robot", python_module("robot_sim.robot_process", "--lcm-url", url, "--mode", mode,
                                                   "--duration", str(duration_s), "--seed", str(seed),
                                                   *robot_options))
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
        echo = group.start("echo", python_module("tools.bench.bench_lcm", "--echo", url))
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
    as the robot loop in real-time mode, with nothing to compute, under this process's scheduling.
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


def floor_in_child(duration_s: float, robot_options: tuple[str, ...]) -> tuple[float, float]:
    """``empty_tick_overruns_per_s`` in a child process under the robot's scheduling options."""
    with ProcessGroup(cwd=REPO_ROOT, env=ENVIRONMENT) as group:
        child = group.start("floor", python_module("tools.bench.bench_lcm", "--floor-s", str(duration_s), *robot_options))
        code = child.wait(STARTUP_TIMEOUT_S + 2 * duration_s)
    lines = child.output.splitlines()
    if code != 0 or not lines:
        raise BenchError(f"empty-tick floor run failed (status {code}):\n{child.output[-2000:]}")
    overruns, late_events = json.loads(lines[-1])
    return overruns, late_events


def _floor_main(duration_s: float, priority: int | None, cpus: str | None) -> int:
    """The floor child: apply the scheduling, run the empty-tick pacer, print [overruns/s, late events/s]."""
    try:
        apply_realtime(request_from_arguments(priority, cpus))
    except RealtimeRefused as error:
        print(f"bench_lcm: {error}", file=sys.stderr)
        return 2
    print(json.dumps(list(empty_tick_overruns_per_s(duration_s))))
    return 0


def realtime_refusal() -> str | None:
    """Why this host will not run the headline's real-time scheduling, or None when it will."""
    try:
        request_from_arguments(ROBOT_RT_PRIORITY, ",".join((ROBOT_CPU, ADAPTER_CPU)))
    except RealtimeRefused as error:
        return str(error)
    return None


def _median(values: list[float | None]) -> float | None:
    """Median of the values that are not None."""
    present = [v for v in values if v is not None]
    return round(statistics.median(present), 4) if present else None


def _realtime_figures(runs: list[tuple[dict[str, Any], dict[str, Any]]], floors: list[tuple[float, float]],
                      suffix: str = "") -> dict[str, Any]:
    """The real-time run's figures (medians over repeats), each key ending in ``suffix``."""
    figures = {
        "lcm_roundtrip_ms_p50": _median([robot["roundtrip_ms_p50"] for robot, _ in runs]),
        "lcm_roundtrip_ms_p99": _median([robot["roundtrip_ms_p99"] for robot, _ in runs]),
        "adapter_period_jitter_ms_p99": _median([adapter["period_jitter_ms_p99"] for _, adapter in runs]),
        "adapter_period_jitter_ms_p50": _median([adapter["period_jitter_ms_p50"] for _, adapter in runs]),
        "realtime_adapter_tick_ms_p50": _median([adapter["tick_ms_p50"] for _, adapter in runs]),
        "realtime_overruns_per_s": _median([robot["overruns"] / robot["robot_time_s"] for robot, _ in runs]),
        "realtime_overruns_per_s_floor": _median([overruns for overruns, _ in floors]),
        "realtime_late_events_per_s": _median([robot["late_events"] / robot["robot_time_s"] for robot, _ in runs]),
        "realtime_late_events_per_s_floor": _median([events for _, events in floors]),
        "realtime_runtime_overruns": sum(robot["runtime_overruns"] for robot, _ in runs),
        "realtime_worst_tick_runtime_ms": max(robot["worst_tick_runtime_ms"] for robot, _ in runs),
    }
    return {f"{key}{suffix}": value for key, value in figures.items()}


def run(realtime_s: float = 60.0, lockstep_s: float = 10.0, repeats: int = 1, seed: int = 0,
        rt: bool = True, lockstep_repeats: int = LOCKSTEP_REPEATS) -> dict[str, Any]:
    """Measure the LCM figures (medians over ``repeats`` runs of each kind, and over ``lockstep_repeats``
    lockstep runs of each scheduling); real time with and without rt."""
    ok, message = multicast_self_test(_private_url())
    if not ok:
        raise BenchError(message)
    refusal = realtime_refusal() if rt else "not asked for (--no-rt)"
    schedulings = {"": ORDINARY_SCHEDULING} if refusal else {"": REALTIME_SCHEDULING,
                                                             "_without_rt": ORDINARY_SCHEDULING}
    pingpong = [statistics.median(lcm_pingpong_ms()) for _ in range(repeats)]
    realtime: dict[str, list] = {suffix: [] for suffix in schedulings}
    floors: dict[str, list] = {suffix: [] for suffix in schedulings}
    for _ in range(repeats):  # the schedulings alternate, so host load hits them alike
        for suffix, scheduling in schedulings.items():
            realtime[suffix].append(_two_process_run("realtime", realtime_s, seed, scheduling))
        for suffix, (robot_options, _) in schedulings.items():
            floors[suffix].append(floor_in_child(realtime_s, robot_options))
    lockstep: dict[str, list] = {suffix: [] for suffix in schedulings}
    # lockstep waits on every exchange, so it gains from the scheduling too
    for _ in range(max(repeats, lockstep_repeats)):
        for suffix, scheduling in schedulings.items():
            lockstep[suffix].append(_two_process_run("lockstep", lockstep_s, seed, scheduling))
    results: dict[str, Any] = {"lcm_pingpong_ms_p50": _median(pingpong)}
    for suffix in schedulings:
        results.update(_realtime_figures(realtime[suffix], floors[suffix], suffix))
    results["realtime_scheduling"] = (f"ordinary scheduler; real-time scheduling {refusal}" if refusal else
                                      f"SCHED_FIFO robot {ROBOT_RT_PRIORITY} on CPU {ROBOT_CPU}, adapter "
                                      f"{ADAPTER_RT_PRIORITY} on CPU {ADAPTER_CPU} (_without_rt: ordinary scheduler)")
    results["realtime_run_s"] = realtime_s
    for suffix, runs in lockstep.items():
        results.update({
            f"lockstep_realtime_factor{suffix}": _median([robot["realtime_factor"] for robot, _ in runs]),
            f"lockstep_runs{suffix}": len(runs),
            f"lockstep_misses{suffix}": sum(robot["misses"] for robot, _ in runs),
            f"lockstep_resends{suffix}": sum(robot["resends"] for robot, _ in runs),
        })
    return results


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the benchmarks and print them as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realtime-s", type=float, default=60.0, help="robot time of the real-time run, s")
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="robot time of the lockstep run, s")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--lockstep-repeats", type=int, default=LOCKSTEP_REPEATS,
                        help="lockstep runs of each scheduling, the figure is their median")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-rt", action="store_true",
                        help="real-time run under the ordinary scheduler only (the bench before SCHED_FIFO)")
    parser.add_argument("--echo", metavar="URL", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--floor-s", type=float, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--rt-priority", type=int, default=None, help=argparse.SUPPRESS)  # floor child only
    parser.add_argument("--cpus", default=None, help=argparse.SUPPRESS)  # floor child only
    args = parser.parse_args(argv)
    if args.echo:
        print("echoing", flush=True)
        return _echo(args.echo, ECHO_LIFETIME_S)
    if args.floor_s is not None:
        return _floor_main(args.floor_s, args.rt_priority, args.cpus)
    try:
        results = run(args.realtime_s, args.lockstep_s, args.repeats, args.seed, rt=not args.no_rt,
                      lockstep_repeats=args.lockstep_repeats)
    except BenchError as error:
        print(f"bench_lcm: {error}", file=sys.stderr)
        return 1
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
