"""The paper's experiments in simulation, with numbers and plots (in process, lockstep-equivalent).

    python -m tools.paper.experiments all [--seeds 0 1 2]   # every figure of tools.paper.figures, then results/REPORT.md
    python -m tools.paper.experiments impulse              # Figure 6 (tools.paper.figure6): impulse rejection
    python -m tools.paper.experiments gravity              # Figure 4: time-varying gravity
    python -m tools.paper.experiments water                # Figure 7: box of water, sudden lateral commands

Each figure is a function ``run(seeds, ...) -> dict`` named in ``tools.paper.figures``; the runner writes its
result to `results/<name>.json` (with its ``claims`` list) and rebuilds `results/REPORT.md`
(``tools.paper.report``). A figure whose function is missing, or still takes a single seed, is reported as
missing, and the others run. The policies are the adapter's own
(`passthrough`, `mpc`, `mpc+finetune`) with the shipped models; the robot runs through the same
command mux as the robot process. An experiment's runs are independent and run in worker
processes, or on a Ray cluster with `--ray ADDRESS` (`--ray local` starts one here).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from tqdm import tqdm

from tools.paper import figures, report
from tools.paper.claims import check_claims
from tools.pipeline import parallel, provenance
from tools.pipeline.experiment_runs import RESULTS

def gravity(seed: int = 0, workers: int | None = None, ray_address: str | None = None) -> dict:
    """Figure 4 on one seed: literal and matched MLP filter (tools.paper.figure4, which runs any seeds)."""
    from tools.paper import figure4

    return figure4.run([seed], workers, ray_address, RESULTS)


def water(seed: int = 0, policy: str = "mpc", workers: int | None = None, ray_address: str | None = None) -> dict:
    """Figure 7: box of water, lateral command pulses standing and at 0.8 m/s (tools/paper/figure7.py, one seed)."""
    from tools.paper import figure7

    return figure7.run([seed], policy, workers=workers, ray_address=ray_address)


def run_figures(names: list[str], seeds: list[int], workers: int | None = None, ray_address: str | None = None,
                results: pathlib.Path = RESULTS) -> dict[str, str]:
    """Run each named figure over ``seeds`` and write ``results/<name>.json``; the outcome of each by name."""
    outcomes = {}
    for name in tqdm(names, desc="figures", unit="figure", file=sys.stderr):
        figure = figures.BY_NAME[name]
        try:
            function = figures.resolve(figure)
        except figures.FigureUnavailable as reason:
            outcomes[name] = f"missing: {reason}"
            print(f"[experiments] {outcomes[name]}", file=sys.stderr, flush=True)
            continue
        result = figures.call(function, seeds=seeds, workers=workers, ray_address=ray_address)
        check_claims(result.get("claims", []), f"{figure.function}")
        if not result.get("claims"):
            outcomes[name] = f"ran, but {figure.function} returned no claims"
        else:
            held = sum(record["holds"] for record in result["claims"])
            outcomes[name] = f"ran: {held} of {len(result['claims'])} claims hold"
        provenance.write_json(result, results / f"{name}.json", seeds=seeds)  # the figure's own block if it has one
        print(f"[experiments] {figure.label}: {outcomes[name]}", file=sys.stderr, flush=True)
    return outcomes


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: run the figures, then rebuild results/REPORT.md from the JSON."""
    runnable = [figure.name for figure in figures.FIGURES if figure.function is not None]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="+", choices=[*runnable, "all"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--no-report", action="store_true", help="do not rebuild results/REPORT.md")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    names = runnable if "all" in args.experiment else list(dict.fromkeys(args.experiment))
    with parallel.ray_connection(args.ray, args.workers):  # one Ray connection for all the experiments
        outcomes = run_figures(names, args.seeds, args.workers, args.ray)
    if not args.no_report:
        report.run(results_dir=str(RESULTS), run_log=outcomes)
    for name, outcome in outcomes.items():
        print(f"{figures.BY_NAME[name].label}: {outcome}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
