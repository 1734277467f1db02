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

from common.stop_flag import limit_native_threads

limit_native_threads()  # one BLAS thread, as in the robot process; must precede the numpy import

import numpy as np  # noqa: E402

from robot_sim.cmpc import ConvexMpc
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

SIM_SECONDS = 10.0
WARMUP_TICKS = 250
INTERLEAVE_TICKS = 250  # 0.5 s of robot time per block when old and new path alternate
COMMAND = np.array([0.3, 1.0, 0.1])  # turning trot with a lateral part
SPARSE_MPC = {"locomotion": {"mpc": {"formulation": "sparse"}}}
OPTIONAL_SECTIONS = ("tools.bench.bench_codec", "tools.bench.bench_lcm", "tools.bench.bench_link", "tools.bench.bench_adapter",
                     "tools.bench.bench_adapter_lcm", "tools.bench.bench_cmpc")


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
    for _ in range(WARMUP_TICKS):
        sim.step(COMMAND)
    timer.times_ms.clear()
    ticks = int(sim_seconds / sim.control_dt)
    start = time.perf_counter()
    for _ in range(ticks):
        sim.step(COMMAND)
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


def bench_against_reference(sim_seconds: float = SIM_SECONDS) -> dict:
    """The new path (compiled tick, condensed MPC) against the old one (numpy tick, sparse MPC), interleaved.

    All run the same seed and command; blocks of ticks alternate between them so machine noise
    hits all alike. The ratio of old to new total time is `sim_speedup_vs_reference`; the numpy
    tick with the condensed MPC in between separates what the MPC and the compiled tick each give.
    """
    paths = {
        "reference": build_simulation(load_scenario(overrides=SPARSE_MPC), seed=0, backend="reference"),
        "numpy_condensed": build_simulation(load_scenario(), seed=0, backend="reference"),
        "compiled": build_simulation(load_scenario(), seed=0, backend="compiled"),
    }
    walls = dict.fromkeys(paths, 0.0)
    for sim in paths.values():
        sim.reset()
    blocks = int(sim_seconds / paths["compiled"].control_dt) // INTERLEAVE_TICKS
    for _ in range(blocks):
        for name, sim in paths.items():
            start = time.perf_counter()
            for _ in range(INTERLEAVE_TICKS):
                sim.step(COMMAND)
            walls[name] += time.perf_counter() - start
    robot_time = blocks * INTERLEAVE_TICKS * paths["compiled"].control_dt
    return {
        "sim_speedup_vs_reference": round(walls["reference"] / walls["compiled"], 2),
        "sim_speedup_compiled_over_numpy_tick": round(walls["numpy_condensed"] / walls["compiled"], 2),
        "sim_reference_realtime_factor": round(robot_time / walls["reference"], 2),
        "sim_numpy_tick_condensed_mpc_realtime_factor": round(robot_time / walls["numpy_condensed"], 2),
        "sim_compiled_realtime_factor_interleaved": round(robot_time / walls["compiled"], 2),
        "sim_reference_fell": bool(paths["reference"].fallen),
    }


def run(out: str | None = None, sections: tuple[str, ...] = OPTIONAL_SECTIONS, simulation: bool = True) -> dict:
    """Run every section, print each figure, and write the merged JSON if ``out`` is given.

    A section is a module (its ``run()``) or ``module:function``; ``simulation=False`` skips the
    robot-side sections that always run first.
    """
    results = {**bench_simulation(), **bench_against_reference()} if simulation else {}
    for name in sections:
        module_name, _, function = name.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name != module_name:
                raise
            continue
        results.update(getattr(module, function or "run")())
    for key, value in results.items():
        print(f"{key:32s} {value}")
    if out:
        path = pathlib.Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        merged = json.loads(path.read_text()) if path.exists() else {}
        merged.update(results)
        path.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
        kept = path.parent / "runs" / time.strftime("%Y%m%dT%H%M%S.json", time.gmtime())
        kept.parent.mkdir(exist_ok=True)
        kept.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
        print(f"wrote {path} and {kept}")
    return results


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench/results.json")
    parser.add_argument("--only-sim", action="store_true", help="skip the LCM and adapter sections")
    parser.add_argument("--sections", nargs="+", default=None, metavar="MODULE[:FUNCTION]",
                        help="only these sections, without the simulation ones (e.g. tools.bench.bench_adapter:adapter)")
    args = parser.parse_args(argv)
    if args.sections:
        run(args.out, tuple(args.sections), simulation=False)
    else:
        run(args.out, () if args.only_sim else OPTIONAL_SECTIONS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
