"""Collection speed, the one-by-one path against the batched one, interleaved in one run.

    python -m tools.bench.bench_collection --rounds 3

Each round runs the collection `make bench` times (`tools.bench.bench_adapter.bench_collection`: 25
episodes per core, clipped distribution, seed 12345, workers' start-up included) once per path,
in alternating order, so the host's load hits both alike; it also counts the workers' CPU time. Paths: `one_by_one` is the collection
as it was (each worker task runs its episodes one after another on a new simulation cache, chunks
of ceil(jobs / (4 slots)) jobs); `one_by_one_balanced` the same with the batched path's chunks;
`batched` each worker task one batch of robots on the worker's kept simulations. Prints the
episodes per wall minute and per worker CPU minute of every run, their medians, the ratios (to
`one_by_one`) of the medians and of each round, and whether the paths gave identical arrays.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import sys

import numpy as np

from tools.pipeline import steady_state_episodes
from tools.bench.bench_adapter import EPISODES_PER_CORE
from tools.pipeline.parallel import CHUNKS_PER_WORKER, MAX_CHUNK_SIZE

BENCH_SEED = 12345  # as tools.bench.bench_adapter.bench_collection
BENCH_DISTRIBUTION = "clipped"
PATHS = ("one_by_one", "one_by_one_balanced", "batched")


def previous_chunk_size(episodes: int, workers: int) -> int:
    """The chunk size the collection used before balanced chunks: about 4 chunks per slot, at most 16."""
    return max(1, min(MAX_CHUNK_SIZE, math.ceil(episodes / (workers * CHUNKS_PER_WORKER))))


def _children_cpu_s() -> float:
    """CPU seconds (user and system) of this process's finished child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_path(path: str, episodes: int, workers: int) -> dict:
    """One bench collection on ``path``: episodes per wall minute and per worker CPU minute, and the arrays.

    The CPU time of the worker processes (start-up included) is much less sensitive than the wall
    time to other work on a shared host.
    """
    chunk_size = previous_chunk_size(episodes, workers) if path == "one_by_one" else None
    cpu_before = _children_cpu_s()
    result = steady_state_episodes.collect(episodes, seed=BENCH_SEED, workers=workers, quiet=True,
                                          distribution=BENCH_DISTRIBUTION, chunk_size=chunk_size,
                                          batched=path == "batched")
    cpu_s = _children_cpu_s() - cpu_before
    return {"episodes_per_min": episodes / result["wall_s"] * 60.0, "episodes_per_cpu_min": episodes / cpu_s * 60.0,
            "arrays": result["arrays"]}


def _identical(first: dict, second: dict) -> bool:
    """Whether two collections hold the same arrays."""
    return first.keys() == second.keys() and all(np.array_equal(first[key], second[key]) for key in first)


def run(rounds: int = 3, workers: int | None = None, paths: tuple[str, ...] = PATHS) -> dict:
    """Interleaved rounds of every path; the per-run rates, medians and ratios."""
    workers = workers or os.cpu_count() or 1
    episodes = EPISODES_PER_CORE * workers
    rates: dict[str, list[float]] = {path: [] for path in paths}
    cpu_rates: dict[str, list[float]] = {path: [] for path in paths}
    reference, identical = None, True
    for round_index in range(rounds):
        order = paths if round_index % 2 == 0 else tuple(reversed(paths))
        for path in order:
            outcome = run_path(path, episodes, workers)
            rates[path].append(round(outcome["episodes_per_min"], 1))
            cpu_rates[path].append(round(outcome["episodes_per_cpu_min"], 1))
            reference = reference if reference is not None else outcome["arrays"]
            identical &= _identical(reference, outcome["arrays"])
            print(f"round {round_index + 1} {path:20s} {outcome['episodes_per_min']:7.1f} episodes/min, "
                  f"{outcome['episodes_per_cpu_min']:7.1f} episodes per worker CPU minute", flush=True)
    summary = {"episodes": episodes, "workers": workers, "rounds": rounds, "identical_arrays": identical}
    for name, values in (("episodes_per_min", rates), ("episodes_per_cpu_min", cpu_rates)):
        medians = {path: statistics.median(runs) for path, runs in values.items()}
        summary[name], summary[f"median_{name}"] = values, medians
        if "one_by_one" not in paths:
            continue
        for path in paths:
            if path != "one_by_one":
                summary[f"{name}_ratio_of_medians_{path}"] = round(medians[path] / medians["one_by_one"], 3)
                summary[f"{name}_ratio_per_round_{path}"] = [
                    round(new / old, 3) for new, old in zip(values[path], values["one_by_one"])]
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--paths", nargs="+", choices=PATHS, default=list(PATHS))
    parser.add_argument("--out", default=None, help="also write the summary as JSON here")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    summary = run(args.rounds, args.workers, tuple(args.paths))
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as handle:
            handle.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
