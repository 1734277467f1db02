"""Steady-state data for the MLP (Algorithm 1, line 1): constant-command episodes in simulation.

    python -m tools.pipeline.collect_steady_state --episodes 1000 --seed 0 --out data/steady_state_1000.npz

Each episode draws a command from the paper's Gaussian, stands the robot up and holds the command
for 10 s. `--distribution paper` (the default) samples the Gaussian unclipped, as the paper does;
`--distribution clipped` clips each draw to the range the trot supports (|wz| <= 1, |vx| <= 1.5,
|vy| <= 0.6), the project's earlier choice, and the dataset's record says which one made it.
Samples at 100 Hz keep the executed command, the contact phases and the estimated [wz, vx, vy];
the first 2 s are marked as transient (the training windows only use targets after them,
histories may reach back). Episodes that fall are discarded, as in the paper, and counted: the
record keeps each fall's episode, reason and time, and the commands of every attempted episode.

The run writes a shard file every few hundred episodes under `<folder>/shards/<file stem>/` and
merges them into `--out` at the end; run the same command again after an interruption and it
continues from the shards already written. Episodes run in chunks in worker processes on every
core, or on a Ray cluster with `--ray ADDRESS` (`--ray local` starts one here); each chunk runs
as one batch of robots (`robot_sim.batched_simulation`). Episode i's command and seed come from
(seed, i), so the data do not depend on the number of workers, the chunking, the batching, the
shards or the backend. `--grow` appends episodes to an existing unsharded file.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from tools.pipeline import parallel
from tools.pipeline.datasets import load_dataset, save_dataset
from tools.pipeline.steady_state_episodes import DEFAULT_DISTRIBUTION, DISTRIBUTIONS, attempted_commands, collect
from tools.pipeline.steady_state_shards import SHARD_EPISODES, collect_shards, dataset_meta, merge


def _grow(episodes: int, seed: int, out: str, scenario: str | None, workers: int | None, quiet: bool,
          ray_address: str | None, chunk_size: int | None, distribution: str) -> tuple[dict, dict]:
    """Append episodes to an existing unsharded file; return its provenance record and the collect result."""
    existing = load_dataset(out)
    old_distribution = existing.meta.get("distribution", "clipped")  # files from before the option were clipped
    if (existing.meta["seed"], existing.meta.get("scenario"), old_distribution) != (seed, scenario, distribution):
        raise SystemExit(f"{out}: was collected with seed {existing.meta['seed']}, scenario "
                         f"{existing.meta.get('scenario')} and distribution {old_distribution}; grow it with the same")
    first = int(existing.meta["episodes_attempted"])
    result = collect(episodes, seed, first, scenario, workers, quiet=quiet, ray_address=ray_address,
                     chunk_size=chunk_size, distribution=distribution)
    arrays = {key: np.concatenate([existing.arrays[key], value]) if key != "time_s" else value
              for key, value in result["arrays"].items()}
    arrays["attempted_command"] = attempted_commands(seed, first + episodes, distribution)
    old_falls = list(existing.meta["fall_episodes"])
    record = {key: list(existing.meta.get(key, [None] * len(old_falls))) + result["fall_record"][key]
              for key in ("fall_episodes", "fall_reasons", "fall_times_s")}
    meta = dataset_meta(seed, scenario, distribution, first + episodes, int(arrays["episode_index"].size), record)
    save_dataset(out, arrays, meta)
    return meta, result


def run(episodes: int, seed: int, out: str, grow: bool = False, scenario: str | None = None,
        workers: int | None = None, quiet: bool = False, ray_address: str | None = None,
        chunk_size: int | None = None, distribution: str = DEFAULT_DISTRIBUTION,
        shard_episodes: int = SHARD_EPISODES) -> dict:
    """Collect (resuming from shards) or grow a dataset file and return a summary."""
    start = time.perf_counter()
    if grow and os.path.exists(out):
        meta, _ = _grow(episodes, seed, out, scenario, workers, quiet, ray_address, chunk_size, distribution)
        ran = episodes
    else:
        ran = collect_shards(episodes, seed, out, scenario, workers, quiet, ray_address, chunk_size, distribution,
                             shard_episodes)["episodes_run"]
        meta = merge(out, episodes, seed, scenario, distribution)
    wall_s = time.perf_counter() - start
    summary = {"out": out, "distribution": distribution, "episodes_attempted": meta["episodes_attempted"],
               "episodes_kept": meta["episodes_kept"], "falls": meta["falls"],
               "fall_rate": round(meta["fall_rate"], 4), "episodes_run": ran,
               "episodes_per_min": round(ran / wall_s * 60.0, 1) if ran else None,
               "workers": workers or os.cpu_count() or 1, "ray": ray_address}
    if not quiet:
        print(summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="data/steady_state.npz")
    parser.add_argument("--distribution", choices=sorted(DISTRIBUTIONS), default=DEFAULT_DISTRIBUTION,
                        help="paper: the unclipped Gaussian, falls discarded; clipped: clipped to the trot's range")
    parser.add_argument("--shard-episodes", type=int, default=SHARD_EPISODES, help="episodes per shard file")
    parser.add_argument("--grow", action="store_true", help="append new episodes to an existing unsharded file")
    parser.add_argument("--scenario", default=None)
    parallel.add_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.shard_episodes < 1:
        parser.error("--episodes and --shard-episodes must be at least 1")
    run(args.episodes, args.seed, args.out, args.grow, args.scenario, args.workers, args.quiet, args.ray,
        args.chunk_size, args.distribution, args.shard_episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
