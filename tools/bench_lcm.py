"""LCM benchmarks of the two-process stack: round trip, adapter period jitter, lockstep speed.

    python -m tools.bench_lcm [--realtime-s 8] [--lockstep-s 10] [--repeats 1]

``run()`` returns
- ``lcm_roundtrip_ms_p50`` / ``_p99``: robot publishes a state, the adapter's tape answering it is
  received by the robot (real-time mode, robot and adapter processes, passthrough policy);
- ``adapter_period_jitter_ms_p99``: |interval between the adapter's tapes - 20 ms|, same run;
- ``lockstep_realtime_factor``: robot time / wall time of a lockstep run (full controller);
plus a few counters that say whether the runs were healthy. With ``repeats`` > 1 each figure is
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
from typing import Any

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.lcm_url import multicast_self_test
from tools.process_group import ProcessGroup, python_module, wait_for_line

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
TIMELINE = str(REPO_ROOT / "config" / "timelines" / "forward_1ms.yaml")
STARTUP_TIMEOUT_S = 60.0
WALL_TIMEOUT_FACTOR = 10.0  # a run may take this many times its robot time (plus start-up) before giving up
ENVIRONMENT = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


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


def _median(values: list[float | None]) -> float | None:
    """Median of the values that are not None."""
    present = [v for v in values if v is not None]
    return round(statistics.median(present), 4) if present else None


def run(realtime_s: float = 8.0, lockstep_s: float = 10.0, repeats: int = 1, seed: int = 0) -> dict[str, Any]:
    """Measure the LCM figures (medians over ``repeats`` runs of each kind)."""
    ok, message = multicast_self_test(_private_url())
    if not ok:
        raise BenchError(message)
    realtime = [_two_process_run("realtime", realtime_s, seed) for _ in range(repeats)]
    lockstep = [_two_process_run("lockstep", lockstep_s, seed) for _ in range(repeats)]
    return {
        "lcm_roundtrip_ms_p50": _median([robot["roundtrip_ms_p50"] for robot, _ in realtime]),
        "lcm_roundtrip_ms_p99": _median([robot["roundtrip_ms_p99"] for robot, _ in realtime]),
        "adapter_period_jitter_ms_p99": _median([adapter["period_jitter_ms_p99"] for _, adapter in realtime]),
        "adapter_period_jitter_ms_p50": _median([adapter["period_jitter_ms_p50"] for _, adapter in realtime]),
        "adapter_tick_ms_p50": _median([adapter["tick_ms_p50"] for _, adapter in realtime]),
        "realtime_overruns_per_s": _median([robot["overruns"] / robot["robot_time_s"] for robot, _ in realtime]),
        "lockstep_realtime_factor": _median([robot["realtime_factor"] for robot, _ in lockstep]),
        "lockstep_misses": sum(robot["misses"] for robot, _ in lockstep),
        "lockstep_resends": sum(robot["resends"] for robot, _ in lockstep),
    }


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the benchmarks and print them as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realtime-s", type=float, default=8.0, help="robot time of the real-time run, s")
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="robot time of the lockstep run, s")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        results = run(args.realtime_s, args.lockstep_s, args.repeats, args.seed)
    except BenchError as error:
        print(f"bench_lcm: {error}", file=sys.stderr)
        return 1
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
