"""The framework's floor at each suite case: the MLP's own steady-state error beside the disturbance's effect.

    python -m tools.paper.disturbance_suite.floor [--workers 2] [--out results/suite_floor.json]

The framework regulates the estimate to the MLP's steady state: it drives e = v_ss_hat - v to zero.
At a command where the MLP is off by b, an undisturbed robot sees e = b and the framework moves it by
b; under a disturbance it sees b plus the disturbance's part d, and cancels both. It cannot tell them
apart, so where |d| is below |b| it adds more error than it removes.

Each suite case and seed runs once with the ``mlp`` policy (the estimate only: no tape, so the robot
walks exactly as under ``passthrough``), and so does the undisturbed robot at the case's operating
point with the same seed. After the start-up, per run, the mean of e (v_x, v_y), of the estimator's
error v - true and of the tracking error true - command. Per case: b = e undisturbed, d = e in the
case minus b, and the steady offset the framework would leave if it cancelled all of e,
|mean(true - command) + mean(e)|, against passthrough's |mean(true - command)| (planar, means over
seeds). With ``--suite-result`` (default results/suite.json) each case's measured verdict is set
beside that prediction: ``mpc`` worse than passthrough by more than 2 standard errors (claim (c)).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from dataclasses import dataclass

import numpy as np

from tools.paper.disturbance_suite.cases import SPLITS, SUITE_FILE, Case, load_suite, scenario_overrides
from tools.pipeline import parallel, provenance
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment

RESULTS = pathlib.Path("results")
PLANAR = ("vx", "vy")
UNDISTURBED = "undisturbed"


@dataclass(frozen=True)
class FloorJob:
    """One estimate-only run: a case (or the undisturbed robot) at a point, one seed."""

    case: Case | None  # None: undisturbed
    point: str
    command: tuple[float, float, float]
    seed: int
    duration_s: float
    startup_s: float


def run_one(job: FloorJob) -> dict:
    """Means after the start-up of e, v - true and true - command (v_x, v_y) of one run."""
    overrides = {} if job.case is None else scenario_overrides(job.case, job.seed)
    arrays, fell = run_experiment(ExperimentRun("mlp", constant_command(job.command), job.duration_s, job.seed,
                                                scenario_overrides=overrides))
    scored = arrays["time_s"] >= job.startup_s
    e, v, true, u = (np.stack([arrays[f"{key}_{axis}"][scored] for axis in PLANAR]) for key in ("e", "v", "true", "u"))
    return {"case": UNDISTURBED if job.case is None else job.case.name, "point": job.point, "seed": job.seed,
            "fell": bool(fell), "e": e.mean(axis=1).tolist(), "estimator": (v - true).mean(axis=1).tolist(),
            "tracking": (true - u).mean(axis=1).tolist()}


def run_batch(jobs: list[FloorJob]) -> list[dict]:
    """The runs of one worker task."""
    return [run_one(job) for job in jobs]


def _mean(rows: list[dict], key: str) -> np.ndarray:
    """Mean over rows (seeds) of a planar vector."""
    return np.mean([row[key] for row in rows], axis=0)


def case_floor(runs: list[dict], case: str, point: str) -> dict:
    """b, d and the predicted offsets of one case, from its runs and the undisturbed runs of the same seeds."""
    walked = {r["seed"]: r for r in runs if r["case"] == case and not r["fell"]}
    undisturbed = {r["seed"]: r for r in runs if r["case"] == UNDISTURBED and r["point"] == point and not r["fell"]}
    seeds = sorted(walked.keys() & undisturbed.keys())
    if not seeds:  # the robot fell in every seed without the framework: there is no steady state to compare
        return {"point": point, "seeds": [], "fell_in_every_seed": True, "predicted_worse": None}
    mine, base = [walked[s] for s in seeds], [undisturbed[s] for s in seeds]
    bias, seen, tracking = _mean(base, "e"), _mean(mine, "e"), _mean(mine, "tracking")
    effect = seen - bias
    passthrough, cancelled = float(np.hypot(*tracking)), float(np.hypot(*(tracking + seen)))
    return {"point": point, "seeds": seeds, "mlp_bias": bias.tolist(), "disturbance_part": effect.tolist(),
            "mlp_bias_planar": float(np.hypot(*bias)), "disturbance_part_planar": float(np.hypot(*effect)),
            "steady_offset_passthrough": passthrough, "steady_offset_if_e_cancelled": cancelled,
            "predicted_worse": cancelled > passthrough}


def measured_worse(suite_result: dict, case: str) -> bool | None:
    """Whether the suite measured ``mpc`` worse than passthrough by more than 2 SE in ``case`` (None: not run)."""
    cell = suite_result.get("cells", {}).get(f"{case}/mpc")
    if cell is None:
        return None
    return bool(cell["excess_planar"] > 2.0 * cell["excess_planar_se"])


def run(suite_file: pathlib.Path = SUITE_FILE, out: pathlib.Path = RESULTS / "suite_floor.json",
        suite_result: pathlib.Path | None = RESULTS / "suite.json", workers=None, ray_address=None) -> dict:
    """Run every case and the undisturbed points, write the JSON, return it."""
    suite = load_suite(suite_file)
    origin = provenance.record(seeds=sorted({s for split in SPLITS for s in getattr(suite, split).seeds}),
                               configs=[suite_file])
    jobs, undisturbed = [], set()
    for split in SPLITS:
        part = getattr(suite, split)
        for case in part.cases:
            command = tuple(float(v) for v in suite.points[case.point])
            for seed in part.seeds:
                jobs.append(FloorJob(case, case.point, command, seed, suite.duration_s, suite.startup_s))
                if (case.point, seed) not in undisturbed:
                    undisturbed.add((case.point, seed))
                    jobs.append(FloorJob(None, case.point, command, seed, suite.duration_s, suite.startup_s))
    runs = parallel.run_jobs(run_batch, jobs, workers, ray_address, progress="floor")
    measured = json.loads(suite_result.read_text()) if suite_result is not None and suite_result.is_file() else {}
    cases = {}
    for split in SPLITS:
        for case in getattr(suite, split).cases:
            row = {"split": split, **case_floor(runs, case.name, case.point)}
            row["measured_worse"] = measured_worse(measured, case.name)
            cases[case.name] = row
    judged = [row for row in cases.values() if row["measured_worse"] is not None and row["predicted_worse"] is not None]
    agree = sum(row["predicted_worse"] == row["measured_worse"] for row in judged)
    result = {"provenance": origin, "suite_file": str(suite_file),
              "suite_result": str(suite_result) if measured else None,
              "suite_result_commit": measured.get("provenance", {}).get("commit"),
              "prediction_agrees": {"cases": len(judged), "agree": agree},
              "cases": cases, "runs": runs}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return result


def show(result: dict) -> str:
    """One line per case: b, d, the offsets, the prediction and the measured verdict."""
    lines = [f"{'case':34s} {'split':10s} {'|b|':>7s} {'|d|':>7s} {'pass':>7s} {'e=0':>7s}  predicted  measured"]
    for name, row in result["cases"].items():
        if row["predicted_worse"] is None:
            lines.append(f"{name:34s} {row['split']:10s} fell in every seed without the framework")
            continue
        verdict = {None: "-", True: "worse", False: "not worse"}[row["measured_worse"]]
        lines.append(f"{name:34s} {row['split']:10s} {row['mlp_bias_planar']:7.4f} {row['disturbance_part_planar']:7.4f} "
                     f"{row['steady_offset_passthrough']:7.4f} {row['steady_offset_if_e_cancelled']:7.4f}  "
                     f"{'worse' if row['predicted_worse'] else 'not worse':9s}  {verdict}")
    agree = result["prediction_agrees"]
    lines.append(f"prediction agrees with the suite's (c) verdict for mpc in {agree['agree']} of {agree['cases']} cases")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=pathlib.Path, default=SUITE_FILE)
    parser.add_argument("--suite-result", type=pathlib.Path, default=RESULTS / "suite.json")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "suite_floor.json")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    print(show(run(args.suite, args.out, args.suite_result, args.workers, args.ray)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
