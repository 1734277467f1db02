"""A small ablation of the MLP's training: each option against the paper's recipe, on the same data, over seeds.

    python -m tools.pipeline.train_ablation --data data/steady_state_paper_train.npz \
        --test-data data/steady_state_paper_test.npz --episodes 12000 --seeds 0 1 2

Variants (``VARIANTS``, fields of ``adapter.train_mlp.TrainConfig``): the paper's recipe (AdamW, weight
decay 1e-2, lr 1e-3 x0.1 on plateau, 15,000 iterations, standardised inputs), no input normalisation,
a cosine or constant learning rate, no or more weight decay, early stopping on the validation split,
and four times longer training. The test set and the metric are the tables' (max over held-out
episodes of the per-episode MAE); the report gives max / p95 / median per variant over seeds and the
training time, and writes ``results/training_ablation.json`` with provenance.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from tools.pipeline import provenance, train_steady_state

ITERATIONS = 15_000
LONGER = 4  # the "longer" variant's iterations, in multiples of the paper's
VARIANTS: dict[str, dict] = {
    "paper_recipe": {},
    "no_input_normalisation": {"normalise_inputs": False},
    "cosine_lr": {"lr_schedule": "cosine"},
    "constant_lr": {"lr_schedule": "constant"},
    "no_weight_decay": {"weight_decay": 0.0},
    "weight_decay_0.1": {"weight_decay": 0.1},
    "early_stopping": {"early_stopping_patience": 8},
    "longer_training": {"iterations_factor": LONGER},
}
FIGURES = ("heldout_max_episode_mae", "heldout_p95_episode_mae", "heldout_median_episode_mae")


def run_variant(data: str, test_data: str, episodes: int | None, options: dict, seeds, history: int = 10,
                iterations: int = ITERATIONS) -> dict:
    """One variant over ``seeds``: the held-out figures per seed and their means, and the training time."""
    options = dict(options)
    steps = iterations * options.pop("iterations_factor", 1)
    per_seed = []
    for seed in seeds:
        start = time.perf_counter()
        summary = train_steady_state.run(data, None, history, episodes, steps, seed, test_data, quiet=True,
                                         options=options)
        per_seed.append({"seed": seed, **{key: summary[key] for key in FIGURES},
                         "best_iteration": summary["best_iteration"], "iterations_run": summary["iterations_run"],
                         "train_s": round(time.perf_counter() - start, 1)})
    means = {key: float(np.mean([row[key] for row in per_seed])) for key in FIGURES}
    return {"options": {**options, "iterations": steps}, "per_seed": per_seed, "mean": means}


def run(data: str, test_data: str, episodes: int | None = None, seeds=(0, 1, 2), variants: dict | None = None,
        iterations: int = ITERATIONS, out: str | None = "results/training_ablation.json") -> dict:
    """Every variant over ``seeds``; the table, with the paper's recipe as the reference row."""
    block = provenance.record(seeds=list(seeds), models=[])
    block["data"] = provenance.file_hashes([data, test_data])
    rows = {name: run_variant(data, test_data, episodes, options, seeds, iterations=iterations)
            for name, options in (VARIANTS if variants is None else variants).items()}
    result = {"metric": "max over held-out episodes of the per-episode MAE (the tables'); p95 and median beside",
              "data": data, "test_data": test_data, "episodes": episodes, "seeds": list(seeds), "variants": rows,
              "provenance": block}
    if out:
        provenance.write_json(result, out)
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--test-data", required=True)
    parser.add_argument("--episodes", type=int, default=None, help="first N attempted training episodes")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=sorted(VARIANTS))
    parser.add_argument("--iterations", type=int, default=ITERATIONS)
    parser.add_argument("--out", default="results/training_ablation.json")
    args = parser.parse_args(argv)
    result = run(args.data, args.test_data, args.episodes, args.seeds, {name: VARIANTS[name] for name in args.variants},
                 args.iterations, args.out)
    print(json.dumps({name: row["mean"] for name, row in result["variants"].items()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
