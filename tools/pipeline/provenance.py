"""What produced a result: commit, model and config file hashes, seeds and command line.

Every ``results/*.json`` carries a ``provenance`` block made by :func:`record` when its run starts
(so a model file replaced during a long run does not pass for the one that ran), and
``tools.paper.report`` compares its model hashes with the shipped files (:func:`staleness`).

    block = provenance.record(seeds=[0, 1, 2], configs=["config/scenarios/water_box.yaml"])
    provenance.write_json({**result, "provenance": block}, "results/water.json")

Models: the files the run's policies load. By default the adapter's own defaults
(``adapter.framework_policy.FrameworkConfig``: the shipped MLP and DMDc model); a run that loads
others names them. Configs: the base config files every scenario reads (``robot_sim.scenario``)
plus the files the run names.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import pathlib
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODELS_DIR = ROOT / "adapter" / "models"
MODEL_PATTERN = "*.npz"
GIT_TIMEOUT_S = 5.0
CHUNK_BYTES = 1 << 20
NO_PROVENANCE = "no provenance (run before provenance was recorded)"
# Outputs a run writes itself: their being modified does not make the code that ran "dirty".
OUTPUT_FOLDERS = ("results/", "out/", "data/", "bench/runs/")


def sha256_file(path: str | pathlib.Path) -> str:
    """Hex sha256 of a file's bytes; ValueError naming the file when it cannot be read."""
    digest = hashlib.sha256()
    try:
        with pathlib.Path(path).open("rb") as handle:
            for chunk in iter(lambda: handle.read(CHUNK_BYTES), b""):
                digest.update(chunk)
    except OSError as error:
        raise ValueError(f"{path}: cannot hash it ({error}); is the file there?") from error
    return digest.hexdigest()


def relative(path: str | pathlib.Path) -> str:
    """A path as the repository names it (relative to the checkout when inside it)."""
    resolved = pathlib.Path(path).resolve()
    try:
        return str(resolved.relative_to(ROOT))
    except ValueError:
        return str(resolved)


def file_hashes(paths: Iterable[str | pathlib.Path]) -> dict[str, str]:
    """{repository path: sha256} of each file, in sorted order."""
    return {relative(path): sha256_file(path) for path in sorted({str(p) for p in paths})}


def shipped_models(models_dir: pathlib.Path = MODELS_DIR) -> dict[str, str]:
    """{path: sha256} of every model file shipped in ``adapter/models/``."""
    return file_hashes(models_dir.glob(MODEL_PATTERN))


def default_models() -> list[pathlib.Path]:
    """The model files an adapter policy loads unless its config names others."""
    from adapter.framework_policy import FrameworkConfig

    config = FrameworkConfig()
    return [pathlib.Path(config.mlp_model), pathlib.Path(config.dmdc_model)]


def base_configs() -> list[pathlib.Path]:
    """The config files every scenario is built from."""
    from robot_sim.scenario import BASE_FILES, CONFIG_DIR

    return [CONFIG_DIR / name for name in BASE_FILES.values()]


def git_state(root: pathlib.Path = ROOT) -> dict:
    """The checkout's commit and whether tracked files differ from it (None when git cannot say)."""
    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=GIT_TIMEOUT_S)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    changed = [] if not status else [line[3:] for line in status.splitlines()]
    changed = [path for path in changed if not path.startswith(OUTPUT_FOLDERS)]
    return {"commit": commit.strip() if commit else None, "dirty": None if status is None else bool(changed),
            "dirty_files": changed}


def command_line(argv: Sequence[str] | None = None) -> str:
    """This process's command line, a module run with ``python -m`` named as such."""
    argv = list(sys.argv if argv is None else argv)
    first = pathlib.Path(argv[0]) if argv and argv[0] else None
    if first is not None and first.suffix == ".py" and first.resolve().is_relative_to(ROOT):
        module = ".".join(first.resolve().relative_to(ROOT).with_suffix("").parts)
        return " ".join(["python -m", module, *argv[1:]])
    return " ".join(argv)


def record(seeds: Sequence[int] | None = None, configs: Iterable[str | pathlib.Path] = (),
           models: Iterable[str | pathlib.Path] | None = None, command: Sequence[str] | None = None,
           **fields) -> dict:
    """The provenance block of a run starting now: commit, dirty, model and config hashes, seeds, command."""
    model_paths = default_models() if models is None else list(models)
    return {
        **git_state(),
        "command": command_line() if command is None else " ".join(command),
        "seeds": None if seeds is None else [int(seed) for seed in seeds],
        "models": file_hashes(model_paths),
        "configs": file_hashes([*base_configs(), *configs]),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        **fields,
    }


def stamped(result: Mapping, block: dict | None = None, **record_options) -> dict:
    """``result`` with a provenance block (``block``, else one recorded now); an existing block is kept."""
    if "provenance" in result:
        return dict(result)
    return {**result, "provenance": block if block is not None else record(**record_options)}


def write_json(result: Mapping, path: str | pathlib.Path, **record_options) -> pathlib.Path:
    """Write a result JSON with its provenance block (recorded now if ``result`` has none)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stamped(result, **record_options), indent=2) + "\n")
    return path


def staleness(block: Mapping | None, shipped: Mapping[str, str]) -> tuple[str, list[str]]:
    """("current" | "stale" | "none", reasons) of a result's provenance against the shipped model hashes.

    Stale: a shipped model the run loaded now has another hash, or is gone. A run that loaded models
    from outside ``adapter/models/`` (a table's own MLPs) is judged on the shipped ones it loaded.
    """
    if not block:
        return "none", [NO_PROVENANCE]
    reasons = []
    for path, digest in block.get("models", {}).items():
        if path.startswith("adapter/models/"):
            if path not in shipped:
                reasons.append(f"{path} is no longer shipped")
            elif shipped[path] != digest:
                reasons.append(f"{path}: ran on sha256 {digest[:12]}, shipped {shipped[path][:12]}")
    if block.get("dirty"):
        reasons.append("ran from a tree with uncommitted changes")
    stale = any("sha256" in reason or "no longer" in reason for reason in reasons)
    return ("stale" if stale else "current"), reasons
