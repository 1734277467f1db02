"""Dataset files of the offline pipeline: NPZ arrays plus a JSON record of what made them."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import pathlib
import platform
import subprocess
from dataclasses import dataclass
from typing import Any

import numpy as np

DATASET_FORMAT_VERSION = 1
VERSIONED = ("mujoco", "osqp", "torch")  # installed versions recorded with every dataset
META_KEY = "meta_json"


@dataclass(frozen=True)
class Dataset:
    """Arrays and the provenance record of one dataset file."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]


def _git_commit() -> str | None:
    """The source commit, when run from a git checkout."""
    try:
        root = pathlib.Path(__file__).resolve().parents[2]
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(**fields: Any) -> dict[str, Any]:
    """A provenance record: the given fields plus versions, host and time.

    The versions are read from the installed packages' metadata (the same strings as their
    ``__version__``), so a collection process does not import torch (2 s) to name its version."""
    return {
        "format_version": DATASET_FORMAT_VERSION,
        **fields,
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     **{name: importlib.metadata.version(name) for name in VERSIONED}},
        "git_commit": _git_commit(),
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def save_dataset(path: str | pathlib.Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write arrays (float32 where floating) and the provenance record to one NPZ file."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = {key: value.astype(np.float32) if np.issubdtype(value.dtype, np.floating) else value
              for key, value in arrays.items()}
    np.savez_compressed(path, **stored, **{META_KEY: np.array(json.dumps(meta))})


def load_dataset(path: str | pathlib.Path) -> Dataset:
    """Read a dataset file, or raise ValueError saying what is wrong with it and what to do."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: dataset not found; collect it first (python -m tools.pipeline.collect_steady_state)")
    with np.load(path, allow_pickle=False) as data:
        if META_KEY not in data:
            raise ValueError(f"{path}: not a cheetah-adapt dataset (no provenance record); collect it again")
        meta = json.loads(str(data[META_KEY]))
        if meta.get("format_version") != DATASET_FORMAT_VERSION:
            raise ValueError(f"{path}: dataset format {meta.get('format_version')}, this code reads "
                             f"{DATASET_FORMAT_VERSION}; collect it again")
        arrays = {key: data[key] for key in data.files if key != META_KEY}
    return Dataset(arrays, meta)



# Shards: a long collection writes every few hundred episodes to its own file, so an interrupted run
# resumes where it stopped. Shards of one dataset live in one directory (under data/, outside git).
SHARD_PATTERN = "episodes_*.npz"
# Meta fields that must agree between every shard of one dataset (and the run that resumes it).
SHARD_IDENTITY = ("kind", "seed", "scenario", "distribution", "episode_s", "sample_hz")


def shard_directory(dataset_path: str | pathlib.Path) -> pathlib.Path:
    """Where the shards of a dataset file are kept: ``<folder>/shards/<file stem>/``."""
    path = pathlib.Path(dataset_path)
    return path.parent / "shards" / path.stem


def shard_path(directory: pathlib.Path, first: int, count: int) -> pathlib.Path:
    """The file of the shard holding episodes [first, first + count)."""
    return directory / f"episodes_{first:06d}_{first + count:06d}.npz"


def save_shard(directory: pathlib.Path, first: int, count: int, arrays: dict[str, np.ndarray],
               meta: dict[str, Any]) -> pathlib.Path:
    """Write one shard atomically (a temporary file renamed), so a killed run leaves no half shard."""
    final = shard_path(directory, first, count)
    partial = final.with_name(final.stem + ".partial.npz")
    save_dataset(partial, arrays, provenance(**meta, first_episode=first, episodes_attempted=count))
    partial.replace(final)
    return final


def shard_chain(directory: pathlib.Path, identity: dict[str, Any]) -> list[Dataset]:
    """The shards that cover episodes 0, 1, ... without a gap, in order; ValueError on a foreign shard."""
    by_first: dict[int, Dataset] = {}
    for path in sorted(directory.glob(SHARD_PATTERN)):
        if path.name.endswith(".partial.npz"):
            continue
        shard = load_dataset(path)
        differs = {key: (shard.meta.get(key), identity.get(key)) for key in SHARD_IDENTITY
                   if shard.meta.get(key) != identity.get(key)}
        if differs:
            raise ValueError(f"{path}: shard made with other settings {differs} (shard, this run); "
                             f"use another --out or remove {directory}")
        by_first.setdefault(int(shard.meta["first_episode"]), shard)
    chain, next_first = [], 0
    while next_first in by_first:
        chain.append(by_first[next_first])
        next_first += int(by_first[next_first].meta["episodes_attempted"])
    return chain


def chain_episodes(chain: list[Dataset]) -> int:
    """Episodes attempted in a shard chain (it covers [0, this))."""
    return sum(int(shard.meta["episodes_attempted"]) for shard in chain)


def merge_shards(chain: list[Dataset], episodes: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and fall record of episodes [0, episodes) of a shard chain that covers them."""
    if chain_episodes(chain) < episodes:
        raise ValueError(f"the shards cover {chain_episodes(chain)} episodes, {episodes} were asked for")
    with_episodes = [shard for shard in chain if shard.arrays["episode_index"].size]  # all-fall shards hold none
    if not with_episodes:
        raise ValueError(f"every one of the {chain_episodes(chain)} episodes fell; there is nothing to train on")
    keep = [shard.arrays["episode_index"] < episodes for shard in with_episodes]
    per_episode = ("command", "contact_phase", "velocity", "episode_index", "episode_command")
    arrays = {key: np.concatenate([shard.arrays[key][mask] for shard, mask in zip(with_episodes, keep)])
              for key in per_episode}
    arrays["time_s"] = with_episodes[0].arrays["time_s"]
    falls = [(index, reason, time) for shard in chain for index, reason, time in
             zip(shard.meta["fall_episodes"], shard.meta["fall_reasons"], shard.meta["fall_times_s"])
             if index < episodes]
    record = {"fall_episodes": [f[0] for f in falls], "fall_reasons": [f[1] for f in falls],
              "fall_times_s": [f[2] for f in falls]}
    return arrays, record
