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
import itertools
import os
import sys
import time
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from robot_sim.episodes import CommandDistribution, run_episodes
from robot_sim.recording import SignalLog, ticks_per_sample
from robot_sim.scenario import load_scenario
from robot_sim.batch import SimulationCache, worker_cache
from tools.pipeline import parallel
from tools.pipeline.datasets import (chain_episodes, load_dataset, merge_shards, provenance, save_dataset, save_shard,
                            shard_chain, shard_directory)

EPISODE_S = 10.0
TRANSIENT_S = 2.0
SAMPLE_HZ = 100.0
DISTRIBUTIONS = {
    "paper": CommandDistribution(limit=None),  # the paper's Gaussian as drawn; falls are discarded
    "clipped": CommandDistribution(),  # clipped to the trot's supported range (the earlier default)
}
DEFAULT_DISTRIBUTION = "paper"
SHARD_EPISODES = 250  # episodes per shard file: an interruption loses at most this many
SHARDS_PER_BLOCK = 4  # shards per worker-pool run; bounds the results held in memory
EPISODE_ARRAYS = ("command", "contact_phase", "velocity")


class EpisodeJob(NamedTuple):
    """One episode to run: scenario file (None: default), collection seed, episode index, length, distribution."""

    scenario: str | None
    seed: int
    index: int
    duration_s: float
    distribution: str = DEFAULT_DISTRIBUTION


def command_distribution(name: str) -> CommandDistribution:
    """The named command distribution, or ValueError listing the names there are."""
    if name not in DISTRIBUTIONS:
        raise ValueError(f"unknown command distribution {name!r}; choose one of {sorted(DISTRIBUTIONS)}")
    return DISTRIBUTIONS[name]


def episode_seeds(seed: int, index: int, distribution: str = DEFAULT_DISTRIBUTION) -> tuple[np.ndarray, int]:
    """The command and the simulation seed of episode ``index`` of a collection seeded ``seed``.

    Both distributions use the same draw, so a clipped episode is the clipped form of the paper's.
    """
    sequence = np.random.SeedSequence([seed, index])
    command = command_distribution(distribution).sample(np.random.default_rng(sequence))
    sim_seed = int(sequence.generate_state(1)[0])
    return command, sim_seed


def attempted_commands(seed: int, episodes: int, distribution: str) -> np.ndarray:
    """(episodes, 3): the command of every attempted episode [0, episodes), kept or fallen."""
    return np.array([episode_seeds(seed, i, distribution)[0] for i in range(episodes)]).reshape(-1, 3)


def is_fall(result: dict) -> bool:
    """Whether an episode result records a fall (and holds no arrays)."""
    return "fall_reason" in result


def run_episode(job: tuple, simulations: SimulationCache | None = None) -> dict:
    """One episode: its arrays, or {fall_reason, fall_time_s} after a fall (reusing ``simulations``)."""
    job = EpisodeJob(*job)
    command, sim_seed = episode_seeds(job.seed, job.index, job.distribution)
    sim, _ = (simulations or SimulationCache()).start(load_scenario(job.scenario), sim_seed)
    every = ticks_per_sample(sim.control_dt, SAMPLE_HZ)
    log = SignalLog.empty()
    for tick in range(int(round(job.duration_s / sim.control_dt))):
        state = sim.step(command)
        if sim.fallen:
            return {"fall_reason": str(sim.fall), "fall_time_s": round(float(state.time_s), 3)}
        if tick % every == 0:
            log.append(state)
    arrays = log.arrays()
    return {key: arrays[key] for key in ("time_s", *EPISODE_ARRAYS)}


def run_episodes_one_by_one(jobs: list[tuple]) -> list[dict]:
    """The episodes of one worker task, one result per job, one after another on a reused simulation (the oracle)."""
    simulations = SimulationCache()
    return [run_episode(job, simulations) for job in jobs]


def run_episode_batch(jobs: list[tuple]) -> list[dict]:
    """The episodes of one worker task, one result per job: consecutive jobs of one scenario and length
    run together on a batch of robots (`robot_sim.batched_simulation`), with the results of `run_episode`."""
    simulations, results = worker_cache(), []
    for group in _same_settings(jobs):
        group = [EpisodeJob(*job) for job in group]
        first = group[0]
        drawn = [episode_seeds(job.seed, job.index, job.distribution) for job in group]
        scenario = load_scenario(first.scenario)
        every = ticks_per_sample(scenario.control_dt_s, SAMPLE_HZ)
        records = run_episodes(scenario, [seed for _, seed in drawn], np.array([command for command, _ in drawn]),
                               first.duration_s, every, simulations, truth=False)
        results.extend(_episode_result(record) for record in records)
    return results


def _same_settings(jobs: list[tuple]) -> list[list[tuple]]:
    """Runs of consecutive jobs with the same scenario and episode length (each run is one batch)."""
    settings = lambda job: (EpisodeJob(*job).scenario, EpisodeJob(*job).duration_s)  # noqa: E731
    return [list(group) for _, group in itertools.groupby(jobs, settings)]


def _episode_result(record) -> dict:
    """The result dict of `run_episode` from an episode record."""
    if record.fall_reason is not None:
        return {"fall_reason": str(record.fall_reason), "fall_time_s": round(float(record.fall_time_s), 3)}
    return {"time_s": record.time_s, "command": record.command, "contact_phase": record.contact_phase,
            "velocity": record.estimated}


def stack_results(results: list[dict], first_index: int, seed: int, distribution: str) -> tuple[dict, dict]:
    """Arrays of the kept episodes of results for episodes first_index, ...; and the fall record."""
    kept = [first_index + i for i, result in enumerate(results) if not is_fall(result)]
    kept_arrays = [result for result in results if not is_fall(result)]
    stack = {key: np.stack([arrays[key] for arrays in kept_arrays]) if kept_arrays else np.zeros((0, 0, 0))
             for key in EPISODE_ARRAYS}
    stack["time_s"] = kept_arrays[0]["time_s"] if kept_arrays else np.zeros(0)
    stack["episode_index"] = np.array(kept, dtype=np.int64)
    stack["episode_command"] = np.array([episode_seeds(seed, i, distribution)[0] for i in kept]).reshape(-1, 3)
    falls = [(first_index + i, result) for i, result in enumerate(results) if is_fall(result)]
    record = {"fall_episodes": [index for index, _ in falls],
              "fall_reasons": [result["fall_reason"] for _, result in falls],
              "fall_times_s": [result["fall_time_s"] for _, result in falls]}
    return stack, record


class _Progress:
    """Moves the progress bar one episode per result and shows the falls so far."""

    def __init__(self, bar: tqdm):
        self.bar, self.falls = bar, 0

    def __call__(self, _index: int, result: dict) -> None:
        """One episode done."""
        self.falls += is_fall(result)
        self.bar.set_postfix(falls=self.falls, refresh=False)
        self.bar.update()


def collect(episodes: int, seed: int, first_index: int = 0, scenario: str | None = None,
            workers: int | None = None, duration_s: float = EPISODE_S, quiet: bool = False,
            ray_address: str | None = None, chunk_size: int | None = None,
            distribution: str = DEFAULT_DISTRIBUTION, on_result=None, batched: bool = True) -> dict:
    """Run episodes [first_index, first_index + episodes); return stacked arrays of the kept ones.

    ``on_result(index, result)`` is also called as each episode finishes (index counts from 0 here).
    Each worker task runs its episodes as one batch of robots, or with ``batched=False`` one by one
    (the single-robot path; the arrays are identical).
    """
    command_distribution(distribution)
    jobs = [EpisodeJob(scenario, seed, i, duration_s, distribution)
            for i in range(first_index, first_index + episodes)]
    start = time.perf_counter()
    with tqdm(total=episodes, unit="episode", file=sys.stderr, disable=quiet,
              desc=f"episodes {first_index}-{first_index + episodes}") as bar:
        progress = _Progress(bar)

        def report(index: int, result: dict) -> None:
            progress(index, result)
            if on_result is not None:
                on_result(index, result)

        run_batch = run_episode_batch if batched else run_episodes_one_by_one
        results = parallel.run_jobs(run_batch, jobs, workers, ray_address, chunk_size, report)
    stack, record = stack_results(results, first_index, seed, distribution)
    return {"arrays": stack, "falls": record["fall_episodes"], "fall_record": record,
            "wall_s": time.perf_counter() - start, "workers": workers or os.cpu_count() or 1, "ray": ray_address}


def shard_identity(seed: int, scenario: str | None, distribution: str, duration_s: float = EPISODE_S) -> dict:
    """The settings every shard of one collection shares (checked when a run resumes)."""
    return {"kind": "steady_state", "seed": seed, "scenario": scenario, "distribution": distribution,
            "episode_s": duration_s, "sample_hz": SAMPLE_HZ}


class _ShardWriter:
    """Buffers the results of one block of episodes and writes each shard as soon as it is complete."""

    def __init__(self, directory, first: int, episodes: int, shard_episodes: int, identity: dict):
        self.directory, self.first, self.identity = directory, first, identity
        self.bounds = [(start, min(start + shard_episodes, first + episodes))
                       for start in range(first, first + episodes, shard_episodes)]
        self.results: dict[int, dict] = {}

    def __call__(self, index: int, result: dict) -> None:
        """Keep one result; write the shards it completes."""
        self.results[self.first + index] = result
        for start, end in [bound for bound in self.bounds if all(i in self.results for i in range(*bound))]:
            shard_results = [self.results.pop(i) for i in range(start, end)]
            arrays, record = stack_results(shard_results, start, self.identity["seed"], self.identity["distribution"])
            save_shard(self.directory, start, end - start, arrays, {**self.identity, **record})
            self.bounds.remove((start, end))


def collect_shards(episodes: int, seed: int, out: str, scenario: str | None = None, workers: int | None = None,
                   quiet: bool = False, ray_address: str | None = None, chunk_size: int | None = None,
                   distribution: str = DEFAULT_DISTRIBUTION, shard_episodes: int = SHARD_EPISODES,
                   duration_s: float = EPISODE_S) -> dict:
    """Run the episodes of [0, episodes) that no shard of ``out`` holds yet; return episodes run and wall time."""
    directory, identity = shard_directory(out), shard_identity(seed, scenario, distribution, duration_s)
    have = chain_episodes(shard_chain(directory, identity))
    start, ran = time.perf_counter(), 0
    while have < episodes:
        block = min(episodes - have, shard_episodes * SHARDS_PER_BLOCK)
        writer = _ShardWriter(directory, have, block, shard_episodes, identity)
        collect(block, seed, have, scenario, workers, duration_s, quiet, ray_address, chunk_size, distribution,
                on_result=writer)
        have, ran = have + block, ran + block
    return {"episodes_run": ran, "wall_s": time.perf_counter() - start}


def merge(out: str, episodes: int, seed: int, scenario: str | None = None,
          distribution: str = DEFAULT_DISTRIBUTION, duration_s: float = EPISODE_S) -> dict:
    """Write ``out`` from the shards of episodes [0, episodes); return its provenance record."""
    chain = shard_chain(shard_directory(out), shard_identity(seed, scenario, distribution, duration_s))
    arrays, record = merge_shards(chain, episodes)
    arrays["attempted_command"] = attempted_commands(seed, episodes, distribution)
    meta = _dataset_meta(seed, scenario, distribution, episodes, int(arrays["episode_index"].size), record,
                         duration_s)
    save_dataset(out, arrays, meta)
    return meta


def shards_available(out: str, seed: int, scenario: str | None = None,
                     distribution: str = DEFAULT_DISTRIBUTION) -> int:
    """How many episodes from 0 the shards of ``out`` already hold."""
    return chain_episodes(shard_chain(shard_directory(out), shard_identity(seed, scenario, distribution)))


def _dataset_meta(seed: int, scenario: str | None, distribution: str, attempted: int, kept: int,
                  record: dict, episode_s: float = EPISODE_S) -> dict:
    """The provenance record of a merged dataset."""
    return provenance(
        kind="steady_state", seed=seed, scenario=scenario, episodes_attempted=attempted, episodes_kept=kept,
        falls=len(record["fall_episodes"]), fall_rate=len(record["fall_episodes"]) / max(attempted, 1), **record,
        episode_s=episode_s, transient_s=TRANSIENT_S, sample_hz=SAMPLE_HZ, distribution=distribution,
        command_distribution=command_distribution(distribution).__dict__,
    )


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
    meta = _dataset_meta(seed, scenario, distribution, first + episodes, int(arrays["episode_index"].size), record)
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
