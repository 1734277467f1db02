"""The paper's Tables 1 and 2: max per-episode test MAE of the steady-state MLP.

    python -m tools.paper_tables            # writes results/tables.json (needs the 1,000-episode data)

Table 1 varies the number of training episodes (100 and 1,000; the paper's 12,000-episode row is
a longer run: `--large 12000` collects and trains it), Table 2 the history length H (1, 10, 20) at
1,000 episodes. Every row is evaluated on the same held-out episodes (collected with another seed),
so the rows compare models, not test sets; the metric is the maximum over those episodes of the
per-episode mean absolute error, averaged over [wz, vx, vy]. Missing datasets are collected first.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

from tqdm import tqdm

from tools import collect_steady_state, train_steady_state
from tools.datasets import load_dataset

PAPER_TABLE1 = {"100": 0.1301, "1000": 0.0429, "12000": 0.0211}
PAPER_TABLE2 = {"1": 0.0308, "10": 0.0211, "20": 0.0267}  # the paper's Table 2 uses its 12,000 episodes


def _ensure(path: str, episodes: int, seed: int) -> None:
    """Collect (or grow) a dataset until it holds ``episodes`` attempted episodes."""
    have = load_dataset(path).meta["episodes_attempted"] if os.path.exists(path) else 0
    if have < episodes:
        collect_steady_state.run(episodes - have, seed, path, grow=have > 0)


def _row(data: str, test: str, history: int, episodes: int, iterations: int, seed: int, paper: float) -> dict:
    """Train one model and report it next to the paper's number."""
    metrics = train_steady_state.run(data, None, history, episodes, iterations, seed, test, quiet=True)
    print(f"H={history:2d} episodes={episodes:5d}: max held-out episode MAE {metrics['heldout_max_episode_mae']:.4f}"
          f" (paper {paper})", flush=True)
    return {"ours": metrics["heldout_max_episode_mae"], "paper": paper,
            "ours_internal_split": metrics["max_test_episode_mae"], "parameters": metrics["parameters"],
            "ours_p95_episode": metrics["heldout_p95_episode_mae"],
            "ours_mean_episode": metrics["heldout_mean_episode_mae"],
            "worst_episode_command": metrics["heldout_worst_command"],
            "train_episodes": metrics["episodes"]}


def run(data: str = "data/steady_state_train.npz", test: str = "data/steady_state_test.npz",
        episodes: int = 1000, test_episodes: int = 100, large: int | None = None, iterations: int = 15_000,
        seed: int = 0, out: str = "results/tables.json") -> dict:
    """Build both tables and write them."""
    _ensure(data, large or episodes, seed)
    _ensure(test, test_episodes, seed + 1)
    table1 = {str(n): _row(data, test, 10, n, iterations, seed, PAPER_TABLE1[str(n)]) for n in tqdm((100, episodes), desc="Table 1", unit="row", file=sys.stderr)}
    if large:
        table1[str(large)] = _row(data, test, 10, large, iterations, seed, PAPER_TABLE1["12000"])
    table2 = {str(h): _row(data, test, h, episodes, iterations, seed, PAPER_TABLE2[str(h)]) for h in tqdm((1, 10, 20), desc="Table 2", unit="row", file=sys.stderr)}
    result = {
        "table1": table1, "table2": table2,
        "metadata": {
            "metric": "max over held-out test episodes of the per-episode MAE, mean over [wz, vx, vy]",
            "test_data": test, "test_episodes": load_dataset(test).meta["episodes_kept"],
            "train_data": data, "table2_train_episodes": episodes, "paper_table2_train_episodes": 12000,
            "iterations": iterations, "seed": seed,
            "note": "the paper's 12,000-episode row is a longer run: python -m tools.paper_tables --large 12000",
        },
    }
    pathlib.Path(out).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/steady_state_train.npz")
    parser.add_argument("--test-data", default="data/steady_state_test.npz")
    parser.add_argument("--episodes", type=int, default=1000, choices=[1000])
    parser.add_argument("--large", type=int, default=None, help="also the long row, e.g. 12000 episodes")
    parser.add_argument("--iterations", type=int, default=15_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/tables.json")
    args = parser.parse_args(argv)
    run(args.data, args.test_data, args.episodes, large=args.large, iterations=args.iterations, seed=args.seed,
        out=args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
