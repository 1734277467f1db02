"""Regenerate every shipped model in one command: data, MLP, DMDc fit, and their manifest.

    python -m tools.pipeline.build_models            # about an hour on 2 cores (1,000 episodes + 4 min DMDc run)

Steps: collect the steady-state episodes (kept if `--data` already holds enough), train the H = 10
MLP, run the kicked DMDc intervals with that MLP and fit A, B and P0, then write
`adapter/models/manifest.json` recording the commands, seeds, data sizes and metrics that made them.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

from tools.pipeline import collect_steady_state, fit_dmdc, train_steady_state
from tools.pipeline.datasets import load_dataset, provenance

MODELS = pathlib.Path(__file__).resolve().parents[2] / "adapter" / "models"


# The shipped models were made from clipped commands; `make models` keeps that recipe until they
# are retrained on the paper's distribution (README, Tables 1 and 2).
SHIPPED_DISTRIBUTION = "clipped"


def run(episodes: int = 1000, seed: int = 0, data: str = "data/steady_state_train.npz",
        test_data: str | None = "data/steady_state_test.npz", test_episodes: int = 100,
        iterations: int = 15_000, models_dir: pathlib.Path = MODELS) -> dict:
    """Run the whole offline pipeline; return the manifest."""
    have = load_dataset(data).meta["episodes_attempted"] if os.path.exists(data) else 0
    if have < episodes:
        collect_steady_state.run(episodes - have, seed, data, grow=have > 0, distribution=SHIPPED_DISTRIBUTION)
    if test_data and not os.path.exists(test_data):
        collect_steady_state.run(test_episodes, seed + 1, test_data, distribution=SHIPPED_DISTRIBUTION)
    models_dir.mkdir(parents=True, exist_ok=True)
    mlp_path, dmdc_path = str(models_dir / "mlp_h10.npz"), str(models_dir / "dmdc.npz")
    mlp = train_steady_state.run(data, mlp_path, 10, episodes, iterations, seed, test_data)
    dmdc = fit_dmdc.run(mlp_path, dmdc_path, seed)
    manifest = provenance(
        kind="shipped_models",
        command="python -m tools.pipeline.build_models " + " ".join(sys.argv[1:]),
        mlp={"file": "mlp_h10.npz", "data": data, "distribution": SHIPPED_DISTRIBUTION, "episodes": episodes,
             "seed": seed, "iterations": iterations, "metrics": mlp},
        dmdc={"file": "dmdc.npz", "seed": seed, "base_commands": fit_dmdc.BASE_COMMANDS,
              "interval_s": fit_dmdc.INTERVAL_S, "n_delays": fit_dmdc.N_DELAYS, "metrics": dmdc},
    )
    (models_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", default="data/steady_state_train.npz")
    parser.add_argument("--test-data", default="data/steady_state_test.npz")
    parser.add_argument("--iterations", type=int, default=15_000)
    args = parser.parse_args(argv)
    run(args.episodes, args.seed, args.data, args.test_data, iterations=args.iterations)
    return 0


if __name__ == "__main__":
    sys.exit(main())
