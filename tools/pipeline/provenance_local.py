"""Provenance of a results file (local helper of the disturbance suite and friction sweep, to be merged
with the shared provenance module): commit, dirty flag, model hashes, config files and seeds.
"""

from __future__ import annotations

import hashlib
import pathlib
import subprocess

REPO = pathlib.Path(__file__).resolve().parents[2]
MODELS_DIR = REPO / "adapter" / "models"
MODEL_FILES = ("mlp_h10.npz", "dmdc.npz")  # what FrameworkConfig loads by default


def _git(*args: str) -> str:
    """Output of one git command in the repository, or '' when git cannot answer."""
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def sha256(path: pathlib.Path) -> str:
    """Hex sha256 of one file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def provenance(config_files: list[str | pathlib.Path], seeds: list[int] | dict,
               model_files: tuple[str, ...] = MODEL_FILES) -> dict:
    """What produced a result: commit (dirty flag), model and config hashes, seeds."""
    configs = {}
    for name in config_files:
        path = pathlib.Path(name)
        path = path if path.is_absolute() else REPO / path
        configs[str(path.relative_to(REPO))] = sha256(path)
    return {"commit": _git("rev-parse", "HEAD"), "dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
            "models": {name: sha256(MODELS_DIR / name) for name in model_files}, "configs": configs,
            "seeds": seeds}
