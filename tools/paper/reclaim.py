"""Recompute the claims of committed results from the data they hold, with the current claim definitions.

    python -m tools.paper.reclaim [--results results]     # then: make report

For results whose run recorded what a claim's new measure needs (Figure 4's 15-20 s tracking, Figure
6's per-seed scores and peaks, Figure 3's and Figure 7's summaries, the training ablation's rows), the claims are rebuilt by the
figure's own claim code; what the run did not record is listed "needs rerun". The runs themselves are
not redone, so their provenance is unchanged (none for runs before it was recorded); the JSON gets a
``claims_recomputed`` note naming the commit of the code that recomputed them.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from collections.abc import Callable

from tools.paper import figure3, figure4_claims, figure6, figure7, train_ablation
from tools.paper.claims import check_claims
from tools.pipeline import provenance


def _figure3(result: dict) -> list[dict]:
    """Figure 3 from its over-seeds summaries."""
    return figure3.claims(result["summary"])


def _figure7(result: dict) -> list[dict]:
    """Figure 7 from its per-condition summaries."""
    return figure7._claims(result["conditions"], result["setup"].get("sway_floor", "undisturbed_run"))


RECOMPUTE: dict[str, Callable[[dict], list[dict]]] = {
    "figure3": _figure3, "gravity": figure4_claims.recompute_claims, "impulse": figure6.recompute_claims,
    "water": _figure7, "training_ablation": train_ablation.claims,
}


def recompute(results_dir: pathlib.Path) -> dict[str, int]:
    """Rewrite the claims of every recomputable result in ``results_dir``; claims per file."""
    state, counts = provenance.git_state(), {}
    for name, function in RECOMPUTE.items():
        path = results_dir / f"{name}.json"
        if not path.exists():
            continue
        result = json.loads(path.read_text())
        result["claims"] = check_claims(function(result), str(path))
        result["claims_recomputed"] = {"by": "python -m tools.paper.reclaim", "commit": state["commit"],
                                       "dirty": state["dirty"], "from": "the data this JSON holds; the runs "
                                       "were not redone (their provenance is the run's own)"}
        path.write_text(json.dumps(result, indent=2) + "\n")
        counts[name] = len(result["claims"])
    return counts


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=pathlib.Path, default=pathlib.Path("results"))
    args = parser.parse_args(argv)
    print(recompute(args.results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
