"""Dataset files of the offline pipeline: NPZ arrays plus a JSON record of what made them."""

from __future__ import annotations

import datetime
import json
import pathlib
import platform
import subprocess
from dataclasses import dataclass
from typing import Any

import numpy as np

DATASET_FORMAT_VERSION = 1
META_KEY = "meta_json"


@dataclass(frozen=True)
class Dataset:
    """Arrays and the provenance record of one dataset file."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]


def _git_commit() -> str | None:
    """The source commit, when run from a git checkout."""
    try:
        root = pathlib.Path(__file__).resolve().parent.parent
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(**fields: Any) -> dict[str, Any]:
    """A provenance record: the given fields plus versions, host and time."""
    import mujoco
    import osqp
    import torch

    return {
        "format_version": DATASET_FORMAT_VERSION,
        **fields,
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "mujoco": mujoco.__version__,
                     "osqp": osqp.__version__, "torch": torch.__version__},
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
        raise ValueError(f"{path}: dataset not found; collect it first (python -m tools.collect_steady_state)")
    with np.load(path, allow_pickle=False) as data:
        if META_KEY not in data:
            raise ValueError(f"{path}: not a cheetah-adapt dataset (no provenance record); collect it again")
        meta = json.loads(str(data[META_KEY]))
        if meta.get("format_version") != DATASET_FORMAT_VERSION:
            raise ValueError(f"{path}: dataset format {meta.get('format_version')}, this code reads "
                             f"{DATASET_FORMAT_VERSION}; collect it again")
        arrays = {key: data[key] for key in data.files if key != META_KEY}
    return Dataset(arrays, meta)

