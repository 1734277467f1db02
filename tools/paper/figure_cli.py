"""The command line shared by the figure tools: ``--seeds``, the parallel options, the claims printed."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from tools.pipeline import parallel
from tools.paper.claims import claim_lines

DEFAULT_SEEDS = (0, 1, 2)


def figure_main(description: str, run: Callable[..., dict], argv: list[str] | None = None) -> int:
    """Parse the figure options, call ``run(seeds, workers, ray_address)``, print its claims; exit status 0."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.workers, args.ray)
    print("\n".join(claim_lines(result["claims"])))
    return 0
