"""Disturbance suite: tuning and validation cases, passthrough and the framework with its guard on and off.

    python -m tools.paper.disturbance_suite.cli [--splits tuning validation] [--out results/suite.json]
    cheetah-suite --cases load_2kg_offcentre_fwd --policies passthrough mpc --out /tmp/suite.json  # a slice

Cases and the tuning/validation split are in config/suite.yaml. Writes the JSON (runs, per-cell figures,
claims (a)-(d) per split, provenance) and a PNG beside it with the same stem.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

from tools.paper.claims import check_claims, claim_lines
from tools.paper.disturbance_suite.cases import SPLITS, SUITE_FILE, load_suite
from tools.paper.disturbance_suite.claims import SECOND_MEASURE, cells, split_claims
from tools.paper.disturbance_suite.plot import plot
from tools.paper.disturbance_suite.runs import POLICIES, SuiteJob, run_batch
from tools.paper.disturbance_suite.table import table
from tools.pipeline import parallel
from tools.pipeline import provenance

RESULTS = pathlib.Path("results")


def jobs_for(suite, splits, case_names=None, policies=tuple(POLICIES)) -> list[SuiteJob]:
    """Every (split, case, policy, seed) to run."""
    jobs = []
    for split in splits:
        part = getattr(suite, split)
        for case in part.cases:
            if case_names and case.name not in case_names:
                continue
            command = tuple(float(v) for v in suite.points[case.point])
            jobs += [SuiteJob(split, case, policy, seed, command, suite.duration_s, suite.startup_s)
                     for policy in policies for seed in part.seeds]
    return jobs


def run(splits=SPLITS, case_names=None, policies=tuple(POLICIES), suite_file: pathlib.Path = SUITE_FILE,
        out: pathlib.Path = RESULTS / "suite.json", workers=None, ray_address=None) -> dict:
    """Run the suite, write the JSON and PNG, return the summary."""
    if "passthrough" not in policies:
        raise ValueError("the suite scores every column against passthrough: include it in --policies")
    suite = load_suite(suite_file)
    jobs = jobs_for(suite, splits, case_names, policies)
    if not jobs:
        raise ValueError(f"no suite case matches {case_names}; names are in {suite_file}")
    seeds = sorted({seed for split in splits for seed in getattr(suite, split).seeds})
    origin = provenance.record(seeds=seeds, configs=[suite_file])  # before the runs: the code that runs them
    started = time.monotonic()
    runs = parallel.run_jobs(run_batch, jobs, workers, ray_address)
    wall_s = time.monotonic() - started
    table = cells(runs)
    has_all = all(p in policies for p in POLICIES)
    claims = {split: split_claims(runs, table, split) if has_all else [] for split in splits}
    second = {split: split_claims(runs, table, split, SECOND_MEASURE) if has_all else [] for split in splits}
    summary = {"provenance": origin,
               "suite_file": str(suite_file), "duration_s": suite.duration_s, "startup_s": suite.startup_s,
               "wall_s": wall_s, "workers": workers, "seeds": {s: list(getattr(suite, s).seeds) for s in splits},
               "cases": {s: list(dict.fromkeys(r["case"] for r in runs if r["split"] == s)) for s in splits},
               "claims": [record for split in splits for record in claims[split]],  # flat, as tools.paper.report reads
               "claims_by_split": claims, "cells": table, "runs": runs,
               # the same claims on the stride-averaged error, a measure added after the first run
               # (tools.paper.disturbance_suite.claims.SECOND_MEASURE says why); the verdict is "claims"
               "claims_second_measure": second}
    for split in splits:
        check_claims(claims[split], str(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    if has_all and set(splits) == set(SPLITS):
        plot(summary, out.with_suffix(".png"))
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS)
    parser.add_argument("--cases", nargs="+", default=None, help="only these case names")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    parser.add_argument("--suite", type=pathlib.Path, default=SUITE_FILE)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "suite.json")
    parser.add_argument("--show", type=pathlib.Path, default=None, help="print the tables of an existing suite JSON and redraw its PNG")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    if args.show is not None:  # print it, and draw its PNG again beside it
        summary = json.loads(args.show.read_text())
        plot(summary, args.show.with_suffix(".png"))
        return show(summary)
    summary = run(tuple(args.splits), args.cases, tuple(args.policies), args.suite, args.out, args.workers, args.ray)
    return show(summary)


def show(summary: dict) -> int:
    """Print each split's table and claims, and the run time."""
    for split, claims in summary["claims_by_split"].items():
        print(f"--- {split} (seeds {summary['seeds'][split]})")
        if claims:
            print(table(summary, split))
        print("\n".join(claim_lines(claims)))
        second = summary.get("claims_second_measure", {}).get(split)
        if second:
            print("\n".join(claim_lines(second)))
    print(f"wall {summary['wall_s']:.0f} s for {len(summary['runs'])} runs on {summary['workers']} workers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
