"""Train the steady-state MLP (Algorithm 1, line 1) on collected episodes and save it.

    python -m tools.pipeline.train_steady_state --data data/steady_state_train.npz --out adapter/models/mlp_h10.npz

Training follows the paper (AdamW, batch 32, 15,000 iterations, lr 1e-3 cut tenfold on a validation
plateau) with episodes split into train / validation / test. The reported metric is the paper's:
the maximum over test episodes of the per-episode mean absolute error. `--test-data` evaluates on a
separately collected set of episodes as well, which makes runs with different training sizes
comparable on the same test episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from adapter.mlp_windows import episode_windows
from adapter.steady_state_mlp import MlpConfig, save_mlp
from adapter.train_mlp import TrainConfig, episode_mae_report, train_steady_state_mlp
from tools.pipeline.datasets import load_dataset


def windows(path: str, history_steps: int, episodes: int | None = None):
    """Observation rows, targets and episode ids from the first ``episodes`` attempted episodes of a file.

    Counting attempted episodes (falls were discarded at collection) follows the paper: "1,000
    episodes" is what was run, not what was kept.
    """
    dataset = load_dataset(path)
    arrays, meta = dataset.arrays, dataset.meta
    if episodes is not None and meta["episodes_attempted"] < episodes:
        raise SystemExit(f"{path} holds {meta['episodes_attempted']} attempted episodes, {episodes} were asked "
                         "for; collect more with tools.pipeline.collect_steady_state --grow")
    keep = np.ones(arrays["episode_index"].shape, dtype=bool) if episodes is None \
        else arrays["episode_index"] < episodes
    rows = episode_windows(arrays["command"][keep], arrays["contact_phase"][keep], arrays["velocity"][keep],
                           arrays["time_s"], history_steps, float(meta["transient_s"]))
    return rows, meta, int(keep.sum())


def run(data: str, out: str | None = None, history_steps: int = 10, episodes: int | None = None,
        iterations: int = 15_000, seed: int = 0, test_data: str | None = None, quiet: bool = False,
        options: dict | None = None) -> dict:
    """Train one model; return its metrics (and save it when ``out`` is given).

    ``options``: further TrainConfig fields (the ablation's normalisation, schedule, weight decay, early stopping).
    """
    torch.set_num_threads(1)
    (observations, targets, episode_id), meta, used = windows(data, history_steps, episodes)
    mlp_config = MlpConfig(history_steps=history_steps)
    config = TrainConfig(iterations=iterations, seed=seed, **(options or {}))
    start = time.perf_counter()
    result = train_steady_state_mlp(observations.astype(np.float32), targets, episode_id, mlp_config, config,
                                    progress=not quiet)
    summary = {
        "history_steps": history_steps, "episodes": used, "iterations": iterations, "seed": seed,
        "parameters": result.model.num_parameters(),
        "max_test_episode_mae": result.test_report.max_episode_mae,
        "max_test_episode_mae_per_component": result.test_report.max_episode_mae_per_component.tolist(),
        "test_episodes": int(result.split.test.size), "best_iteration": result.best_iteration,
        "iterations_run": result.validation_history[-1][0] if result.validation_history else 0,
        # the checkpoint's criterion, from the training data's own validation episodes (never the test set)
        "best_validation_loss": min((loss for _, loss, _ in result.validation_history), default=None),
        "train_s": round(time.perf_counter() - start, 1),
    }
    if test_data:
        (test_obs, test_targets, test_ids), _, test_used = windows(test_data, history_steps)
        report = episode_mae_report(result.model, test_obs.astype(np.float32), test_targets, test_ids)
        per_episode = report.episode_mae.mean(axis=1)
        worst = int(np.argmax(per_episode))
        summary.update(heldout_max_episode_mae=report.max_episode_mae, heldout_episodes=test_used,
                       heldout_mean_episode_mae=float(per_episode.mean()),
                       heldout_p95_episode_mae=float(np.percentile(per_episode, 95)),
                       heldout_median_episode_mae=float(np.median(per_episode)),
                       heldout_worst_command=load_dataset(test_data).arrays["episode_command"][worst].tolist())
    if out:
        save_mlp(out, result.model, {
            "made_by": "python -m tools.pipeline.train_steady_state", "data": data, "data_seed": meta["seed"],
            "data_episodes_used": used, "data_created_utc": meta["created_utc"], "train_config": config.__dict__,
            "metrics": summary,
        })
        summary["out"] = out
    if not quiet:
        print(json.dumps(summary))
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="dataset from tools.pipeline.collect_steady_state")
    parser.add_argument("--out", default=None, help="model file to write (e.g. adapter/models/mlp_h10.npz)")
    parser.add_argument("--history", type=int, default=10, help="H: the input holds H+1 samples at 100 Hz")
    parser.add_argument("--episodes", type=int, default=None, help="use only the first N episodes")
    parser.add_argument("--iterations", type=int, default=15_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--test-data", default=None, help="separately collected test episodes")
    args = parser.parse_args(argv)
    run(args.data, args.out, args.history, args.episodes, args.iterations, args.seed, args.test_data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
