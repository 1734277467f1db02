"""Regenerate every shipped model in one command: data, MLP, DMDc fit, and the manifest the run writes.

    python -m tools.pipeline.build_models                                   # make models: paper, 12,000 episodes
    python -m tools.pipeline.build_models --distribution clipped --episodes 1000   # the earlier clipped recipe

Steps: collect the steady-state episodes from the named command distribution (the paper's unclipped
Gaussian by default, falls discarded), in resumable shards under `data/shards/` (the files of
`make tables`, so data one has collected serve the other), and the held-out episodes (another
seed); train the H = 10 MLP; run the kicked DMDc intervals with that MLP and fit A, B; then write
`adapter/models/manifest.json` from the run itself: distribution, episodes attempted and kept,
seeds, commit, the sha256 of every file written, and the held-out max / p95 / median episode MAE.
The 12,000-episode build is about an hour of both cores here (collection at ~220 episodes/min).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from tools.pipeline import collect_steady_state, fit_dmdc, provenance, train_steady_state
from tools.pipeline.datasets import load_dataset

MODELS = provenance.MODELS_DIR
MANIFEST = "manifest.json"
MANIFEST_FORMAT = 2  # 2: written by the run, with file hashes (1: the earlier hand-completed form)
DATA = {  # (training file, held-out file) per distribution: the same files as the tables' (tools.paper.paper_tables)
    "paper": ("data/steady_state_paper_train.npz", "data/steady_state_paper_test.npz"),
    "clipped": ("data/steady_state_train.npz", "data/steady_state_test.npz"),
}
DEFAULT_EPISODES = 12_000
TEST_EPISODES = 100
HISTORY_STEPS = 10
DATA_SEED, TEST_SEED = 0, 1  # the tables' collection seeds
DMDC_METRICS = "results/dmdc_fit.json"


def _held(path: str, seed: int, distribution: str) -> int:
    """Episodes attempted in ``path`` if it was collected with this seed and distribution, else 0."""
    if not pathlib.Path(path).is_file():
        return 0
    meta = load_dataset(path).meta
    return int(meta["episodes_attempted"]) if (meta["seed"], meta.get("distribution")) == (seed, distribution) else 0


def ensure_data(path: str, episodes: int, seed: int, distribution: str, workers: int | None = None,
                ray_address: str | None = None) -> dict:
    """Make ``path`` hold at least ``episodes`` episodes (collecting, resuming from shards); return its record."""
    if _held(path, seed, distribution) < episodes:
        collect_steady_state.run(episodes, seed, path, distribution=distribution, workers=workers,
                                 ray_address=ray_address, quiet=True)
    return load_dataset(path).meta


def _data_record(path: str, meta: dict, used: int) -> dict:
    """What the manifest says of one dataset file."""
    return {"file": path, "seed": meta["seed"], "distribution": meta["distribution"],
            "episodes_attempted": int(meta["episodes_attempted"]), "episodes_used": used,
            "episodes_kept": int(meta["episodes_kept"]), "falls": int(meta["falls"]),
            "created_utc": meta["created_utc"], "git_commit": meta.get("git_commit")}


def run(distribution: str = "paper", episodes: int = DEFAULT_EPISODES, seed: int = 0,
        test_episodes: int = TEST_EPISODES, iterations: int = 15_000, data: str | None = None,
        test_data: str | None = None, models_dir: pathlib.Path = MODELS, dmdc_interval_s: float = fit_dmdc.INTERVAL_S,
        dmdc_metrics: str | None = DMDC_METRICS, workers: int | None = None, ray_address: str | None = None) -> dict:
    """Run the whole offline pipeline and write the models and their manifest; return the manifest."""
    block = provenance.record(seeds=[DATA_SEED, TEST_SEED, seed], models=[])
    data, test_data = data or DATA[distribution][0], test_data or DATA[distribution][1]
    train_meta = ensure_data(data, episodes, DATA_SEED, distribution, workers, ray_address)
    test_meta = ensure_data(test_data, test_episodes, TEST_SEED, distribution, workers, ray_address)
    models_dir.mkdir(parents=True, exist_ok=True)
    mlp_path, dmdc_path = models_dir / "mlp_h10.npz", models_dir / "dmdc.npz"
    mlp = train_steady_state.run(data, str(mlp_path), HISTORY_STEPS, episodes, iterations, seed, test_data,
                                 quiet=True)
    dmdc = fit_dmdc.run(str(mlp_path), str(dmdc_path), seed, dmdc_interval_s, workers, plot=None,
                        metrics_out=dmdc_metrics, ray_address=ray_address)
    manifest = {
        "format_version": MANIFEST_FORMAT, "kind": "shipped_models", "written_by_run": True,
        "distribution": distribution, "episodes": episodes,
        "seeds": {"train_data": DATA_SEED, "test_data": TEST_SEED, "mlp_training": seed, "dmdc_data": seed},
        "heldout": {"episodes": mlp["heldout_episodes"], "max": mlp["heldout_max_episode_mae"],
                    "p95": mlp["heldout_p95_episode_mae"], "median": mlp["heldout_median_episode_mae"],
                    "metric": "per-episode MAE, mean of [wz, vx, vy], over the held-out episodes"},
        "files": {path.name: provenance.sha256_file(path) for path in (mlp_path, dmdc_path)},
        "mlp": {"file": mlp_path.name, "history_steps": HISTORY_STEPS, "iterations": iterations, "seed": seed,
                "data": _data_record(data, train_meta, episodes),
                "test_data": _data_record(test_data, test_meta, test_episodes), "metrics": mlp},
        "dmdc": {"file": dmdc_path.name, "seed": seed, "base_commands": fit_dmdc.BASE_COMMANDS,
                 "interval_s": dmdc_interval_s, "n_delays": fit_dmdc.N_DELAYS, "metrics": dmdc},
        "provenance": block,
    }
    (models_dir / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distribution", choices=sorted(DATA), default="paper")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="training episodes attempted")
    parser.add_argument("--test-episodes", type=int, default=TEST_EPISODES, help="held-out episodes attempted")
    parser.add_argument("--seed", type=int, default=0, help="MLP training and DMDc data seed")
    parser.add_argument("--data", default=None, help="training dataset (default: by distribution)")
    parser.add_argument("--test-data", default=None, help="held-out dataset (default: by distribution)")
    parser.add_argument("--iterations", type=int, default=15_000)
    parser.add_argument("--models-dir", type=pathlib.Path, default=MODELS)
    parser.add_argument("--dmdc-interval", type=float, default=fit_dmdc.INTERVAL_S, help="seconds per base command")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--ray", default=None, metavar="ADDRESS", help="Ray cluster for the collection and DMDc runs")
    args = parser.parse_args(argv)
    manifest = run(args.distribution, args.episodes, args.seed, args.test_episodes, args.iterations, args.data,
                   args.test_data, args.models_dir, args.dmdc_interval,
                   DMDC_METRICS if args.models_dir == MODELS else None, args.workers, args.ray)
    print(json.dumps({key: manifest[key] for key in ("distribution", "episodes", "heldout", "files")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
