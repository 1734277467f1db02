"""Walk check: many episodes of commands from the paper's distribution; falls and tracking error.

    python -m tools.pipeline.walk_check --episodes 100 --seed 0

prints one line per episode and, last, a JSON summary with `episodes`, `falls`, `vx_mae`, `vy_mae`,
`wz_mae`: mean absolute error of the true velocity against the command from 2 s to 10 s, averaged
over the episodes that did not fall. Episodes run in chunks in worker processes, or on a Ray cluster
with `--ray ADDRESS` (`--ray local` starts one here); the summary is the same either way. Each
chunk runs as one batch of robots (`robot_sim.batched_simulation`); `--one-by-one` runs the
single-robot path instead, with the same summary.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import numpy as np

from robot_sim.batch import SimulationCache, worker_cache
from robot_sim.episodes import CommandDistribution, EpisodeRecord, run_episode, run_episodes
from robot_sim.scenario import load_scenario
from tools.pipeline import parallel

SETTLE_S = 2.0  # transient dropped before measuring tracking
RECORD_EVERY = 5  # ticks: 100 Hz is plenty for a mean error


def run_check_episode(job: tuple[str | None, int, list[float], float],
                      simulations: SimulationCache | None = None) -> dict:
    """One episode (on a simulation of ``simulations`` when given); returns its summary."""
    scenario_path, seed, command, duration = job
    record = run_episode(load_scenario(scenario_path), seed, np.array(command), duration, RECORD_EVERY, simulations)
    return _summary(seed, command, record)


def _summary(seed: int, command: list[float], record: EpisodeRecord) -> dict:
    """An episode's summary: its fall, or the mean absolute tracking error after the settling time."""
    summary = {"seed": seed, "command": command, "fall": record.fall_reason}
    if record.fall_reason is None:
        keep = record.time_s >= SETTLE_S
        error = np.abs(record.true[keep] - record.command[keep]).mean(axis=0)
        summary.update(wz_mae=float(error[0]), vx_mae=float(error[1]), vy_mae=float(error[2]))
    return summary


def run_episodes_one_by_one(jobs: list[tuple[str | None, int, list[float], float]]) -> list[dict]:
    """The episodes of one worker task, one summary per job, one after another on a reused simulation (the oracle)."""
    simulations = SimulationCache()
    return [run_check_episode(job, simulations) for job in jobs]


def run_episode_batch(jobs: list[tuple[str | None, int, list[float], float]]) -> list[dict]:
    """The episodes of one worker task, one summary per job: consecutive jobs of one scenario and length run
    together on a batch of robots (`robot_sim.batched_simulation`), with the summaries of `run_check_episode`."""
    simulations, summaries = worker_cache(), []
    for (scenario_path, duration), group in itertools.groupby(jobs, lambda job: (job[0], job[3])):
        group = list(group)
        records = run_episodes(load_scenario(scenario_path), [job[1] for job in group],
                               np.array([job[2] for job in group]), duration, RECORD_EVERY, simulations)
        summaries.extend(_summary(job[1], job[2], record) for job, record in zip(group, records))
    return summaries


def _print_episode(index: int, result: dict) -> None:
    """One line per finished episode (in the order they finish)."""
    wz, vx, vy = result["command"]
    status = f"FALL ({result['fall']})" if result["fall"] else f"vx_mae {result['vx_mae']:.3f}"
    print(f"episode {index + 1:4d} cmd wz={wz:+.2f} vx={vx:+.2f} vy={vy:+.2f}: {status}", flush=True)


def episode_summaries(episodes: int, seed: int, duration_s: float = 10.0, scenario: str | None = None,
                      workers: int | None = None, ray_address: str | None = None, chunk_size: int | None = None,
                      batched: bool = True, on_result=None) -> list[dict]:
    """The per-episode summaries of the check, in episode order (commands drawn from ``seed``)."""
    rng = np.random.default_rng(seed)
    distribution = CommandDistribution()
    jobs = [(scenario, seed * 100_000 + i, distribution.sample(rng).tolist(), duration_s) for i in range(episodes)]
    return parallel.run_jobs(run_episode_batch if batched else run_episodes_one_by_one, jobs, workers, ray_address,
                             chunk_size, on_result=on_result)


def run(episodes: int, seed: int, duration_s: float = 10.0, scenario: str | None = None,
        workers: int | None = None, quiet: bool = False, ray_address: str | None = None,
        chunk_size: int | None = None, batched: bool = True) -> dict:
    """Run the check and return the summary dictionary (``batched=False``: each worker task one episode at a time)."""
    distribution = CommandDistribution()
    start = time.perf_counter()
    results = episode_summaries(episodes, seed, duration_s, scenario, workers, ray_address, chunk_size, batched,
                                on_result=None if quiet else _print_episode)
    walked = [r for r in results if r["fall"] is None]
    summary = {
        "episodes": episodes,
        "falls": episodes - len(walked),
        "vx_mae": float(np.mean([r["vx_mae"] for r in walked])) if walked else None,
        "vy_mae": float(np.mean([r["vy_mae"] for r in walked])) if walked else None,
        "wz_mae": float(np.mean([r["wz_mae"] for r in walked])) if walked else None,
        "seed": seed,
        "duration_s": duration_s,
        "command_limit": list(distribution.limit),
        "fall_commands": [r["command"] for r in results if r["fall"]],
        "wall_s": round(time.perf_counter() - start, 1),
    }
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per episode")
    parser.add_argument("--scenario", default=None, help="scenario YAML (default: base configs)")
    parallel.add_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="only the JSON summary")
    parser.add_argument("--one-by-one", action="store_true",
                        help="each worker task runs its episodes one at a time (the single-robot path), not as a batch")
    args = parser.parse_args(argv)
    summary = run(episodes=args.episodes, seed=args.seed, duration_s=args.duration, scenario=args.scenario,
                  workers=args.workers, quiet=args.quiet, ray_address=args.ray, chunk_size=args.chunk_size,
                  batched=not args.one_by_one)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
