"""Benchmarks: print figures and write them to a flat JSON object (`make bench`).

Each section is a function returning a flat dict; later sections (LCM, adapter, collection) are
added by their modules. Medians and p99 over one run on this machine; the VM stalls at random,
so p99 measures the host as much as the code.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import sys
import time

import numpy as np

from robot_sim.cmpc import ConvexMpc
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

SIM_SECONDS = 10.0
WARMUP_TICKS = 250
OPTIONAL_SECTIONS = ("tools.bench_lcm", "tools.bench_link", "tools.bench_adapter", "tools.bench_cmpc")


class _TimedMpc:
    """Wraps ConvexMpc.solve to record each solve's wall time."""

    def __init__(self, mpc: ConvexMpc):
        self.mpc, self.times_ms = mpc, []
        self._solve = mpc.solve

    def __call__(self, problem):
        start = time.perf_counter()
        forces = self._solve(problem)
        self.times_ms.append((time.perf_counter() - start) * 1e3)
        return forces


def bench_simulation(sim_seconds: float = SIM_SECONDS) -> dict:
    """Real-time factor of the full robot side in one process, and convex MPC solve times."""
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    timer = _TimedMpc(sim.locomotion.mpc)
    sim.locomotion.mpc.solve = timer
    command = np.array([0.3, 1.0, 0.1])
    for _ in range(WARMUP_TICKS):
        sim.step(command)
    timer.times_ms.clear()
    ticks = int(sim_seconds / sim.control_dt)
    start = time.perf_counter()
    for _ in range(ticks):
        sim.step(command)
    wall = time.perf_counter() - start
    solves = np.array(timer.times_ms)
    return {
        "sim_realtime_factor": round(ticks * sim.control_dt / wall, 2),
        "sim_tick_us_mean": round(wall / ticks * 1e6, 1),
        "cmpc_solve_ms_p50": round(float(np.percentile(solves, 50)), 3),
        "cmpc_solve_ms_p99": round(float(np.percentile(solves, 99)), 3),
        "cmpc_solves": int(solves.size),
        "sim_fell_during_bench": bool(sim.fallen),
    }


def run(out: str | None = None, sections: tuple[str, ...] = OPTIONAL_SECTIONS) -> dict:
    """Run every section, print each figure, and write the merged JSON if ``out`` is given."""
    results = bench_simulation()
    for name in sections:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:
                raise
            continue
        results.update(module.run())
    for key, value in results.items():
        print(f"{key:32s} {value}")
    if out:
        path = pathlib.Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        merged = json.loads(path.read_text()) if path.exists() else {}
        merged.update(results)
        path.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
        print(f"wrote {path}")
    return results


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench/results.json")
    parser.add_argument("--only-sim", action="store_true", help="skip the LCM and adapter sections")
    args = parser.parse_args(argv)
    run(args.out, () if args.only_sim else OPTIONAL_SECTIONS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
