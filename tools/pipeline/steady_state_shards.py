"""Resumable shard files of a steady-state collection: run what no shard holds yet, merge the shards into one dataset.

The run writes a shard file every ``SHARD_EPISODES`` episodes under ``<folder>/shards/<file stem>/``;
run the same collection again after an interruption and it continues from the shards already
written. Every shard carries the settings of its collection (``shard_identity``), checked on resume.
"""

from __future__ import annotations

import time

from tools.pipeline.datasets import (chain_episodes, merge_shards, provenance, save_dataset, save_shard, shard_chain,
                                     shard_directory)
from tools.pipeline.steady_state_episodes import (DEFAULT_DISTRIBUTION, EPISODE_S, SAMPLE_HZ, TRANSIENT_S,
                                                  attempted_commands, collect, command_distribution, stack_results)

SHARD_EPISODES = 250  # episodes per shard file: an interruption loses at most this many
SHARDS_PER_BLOCK = 4  # shards per worker-pool run; bounds the results held in memory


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
    meta = dataset_meta(seed, scenario, distribution, episodes, int(arrays["episode_index"].size), record,
                         duration_s)
    save_dataset(out, arrays, meta)
    return meta


def shards_available(out: str, seed: int, scenario: str | None = None,
                     distribution: str = DEFAULT_DISTRIBUTION) -> int:
    """How many episodes from 0 the shards of ``out`` already hold."""
    return chain_episodes(shard_chain(shard_directory(out), shard_identity(seed, scenario, distribution)))


def dataset_meta(seed: int, scenario: str | None, distribution: str, attempted: int, kept: int,
                  record: dict, episode_s: float = EPISODE_S) -> dict:
    """The provenance record of a merged dataset."""
    return provenance(
        kind="steady_state", seed=seed, scenario=scenario, episodes_attempted=attempted, episodes_kept=kept,
        falls=len(record["fall_episodes"]), fall_rate=len(record["fall_episodes"]) / max(attempted, 1), **record,
        episode_s=episode_s, transient_s=TRANSIENT_S, sample_hz=SAMPLE_HZ, distribution=distribution,
        command_distribution=command_distribution(distribution).__dict__,
    )
