"""Summaries over many episodes, batched against one by one: do they agree within their noise?

    python -m tools.pipeline.batch_agreement --episodes 100 --seed 0

Runs the walk check (`tools.pipeline.walk_check`, clipped commands) and a steady-state collection
(`tools.pipeline.steady_state_episodes`, the paper's distribution) both ways, the batched path and the
single-robot path, on the same seeds. For each summary (falls; mean absolute tracking errors; the
mean estimated velocities after the transient) it prints the two means, their standard errors,
the difference and whether it lies within twice the combined standard error, and the largest
per-episode difference (zero when the paths give identical numbers).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from tools.pipeline import steady_state_episodes, walk_check

AGREEMENT_SIGMAS = 2.0  # a difference within this many combined standard errors agrees


def compare(name: str, batched: np.ndarray, one_by_one: np.ndarray) -> dict:
    """Means, standard errors and per-episode difference of one summary over the episodes of both paths."""
    batched, one_by_one = np.asarray(batched, dtype=float), np.asarray(one_by_one, dtype=float)
    errors = [float(np.std(values, ddof=1) / math.sqrt(values.size)) if values.size > 1 else math.nan
              for values in (batched, one_by_one)]
    difference = float(np.mean(batched) - np.mean(one_by_one))
    noise = math.hypot(*errors)
    per_episode = float(np.max(np.abs(batched - one_by_one))) if batched.shape == one_by_one.shape else math.nan
    return {"summary": name, "batched": float(np.mean(batched)), "one_by_one": float(np.mean(one_by_one)),
            "standard_errors": errors, "difference": difference,
            "agrees": bool(abs(difference) <= AGREEMENT_SIGMAS * noise), "max_per_episode_difference": per_episode}


def walk_check_rows(episodes: int, seed: int, workers: int | None) -> list[dict]:
    """The walk check's summaries compared: falls and the three tracking errors."""
    paths = [walk_check.episode_summaries(episodes, seed, workers=workers, batched=batched) for batched in (True, False)]
    rows = [compare("walk_check falls", *[[r["fall"] is not None for r in path] for path in paths])]
    walked = [[r for r in path if r["fall"] is None] for path in paths]
    for key in ("vx_mae", "vy_mae", "wz_mae"):
        rows.append(compare(f"walk_check {key}", *[[r[key] for r in path] for path in walked]))
    return rows


def collection_rows(episodes: int, seed: int, workers: int | None) -> list[dict]:
    """The collection's summaries compared: falls and the mean estimated [wz, vx, vy] after the transient."""
    paths = [steady_state_episodes.collect(episodes, seed, workers=workers, quiet=True, batched=batched)
             for batched in (True, False)]
    rows = [compare("collection falls", *[np.isin(np.arange(episodes), path["falls"]) for path in paths])]
    for column, name in enumerate(("wz", "vx", "vy")):
        means = []
        for path in paths:
            settled = path["arrays"]["time_s"] >= steady_state_episodes.TRANSIENT_S
            means.append(path["arrays"]["velocity"][:, settled, column].mean(axis=1))
        rows.append(compare(f"collection mean estimated {name}", *means))
    return rows


def run(episodes: int = 100, seed: int = 0, workers: int | None = None) -> dict:
    """Both tools both ways; every comparison and whether all agree."""
    rows = walk_check_rows(episodes, seed, workers) + collection_rows(episodes, seed, workers)
    for row in rows:
        print(f"{row['summary']:34s} batched {row['batched']:+.5f} one-by-one {row['one_by_one']:+.5f} "
              f"(se {row['standard_errors'][0]:.5f}, {row['standard_errors'][1]:.5f}) difference "
              f"{row['difference']:+.2e} {'agrees' if row['agrees'] else 'DOES NOT AGREE'}; largest per-episode "
              f"difference {row['max_per_episode_difference']:.2e}", flush=True)
    return {"episodes": episodes, "seed": seed, "rows": rows, "all_agree": all(row["agrees"] for row in rows)}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--out", default=None, help="also write the comparison as JSON here")
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be at least 2 (a standard error needs two episodes)")
    result = run(args.episodes, args.seed, args.workers)
    print(json.dumps({"all_agree": result["all_agree"], "episodes": result["episodes"]}))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as handle:
            handle.write(json.dumps(result, indent=2) + "\n")
    return 0 if result["all_agree"] else 1


if __name__ == "__main__":
    sys.exit(main())
