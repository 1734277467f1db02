"""Friction sweep: does the adaptation ever fall where the base controller alone walks?

    python -m tools.faults.friction_sweep [--workers 2 | --ray ADDRESS] [--seeds 3]
    python -m tools.faults.friction_sweep --workers 2 --first-seed 3 --name friction_sweep_heldout
    python -m tools.faults.friction_sweep --frictions 0.5 --points lateral_trot --policies passthrough \
        --seeds 1 --duration 6 --out-dir /tmp/sweep      # a tiny grid

Forward trot at 1 m/s and lateral trot at 0.33 m/s with the Figure 6 kicks, on ground of each
friction, for `passthrough`, `mpc` and `mpc+finetune`, each over several seeds. Writes
`results/friction_sweep.json` (per cell: falls over seeds, mean post-kick error of the runs that
walked) with the claim computed from the data, and `results/friction_sweep.png`. Runs go to worker
processes through `tools.pipeline.parallel` (one reused simulation per scenario in each worker task).
The adapter's du rate limit was chosen on seeds 0-2 (adapter.framework_config); seeds 3-5
(``--first-seed 3 --name friction_sweep_heldout``) are its held-out check.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import sys

import numpy as np

from robot_sim.batch import SimulationCache
from tools.pipeline import parallel, provenance
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import RESULTS, ExperimentRun, run_experiment
from tools.pipeline.impulse_protocol import OPERATING_POINTS, impulse_schedule, kick_response, kick_times

FRICTIONS = (0.25, 0.3, 0.35, 0.4, 0.5)
SWEEP_POINTS = ("forward_trot", "lateral_trot")
POLICIES = ("passthrough", "mpc", "mpc+finetune")
ADAPTING = ("mpc", "mpc+finetune")
DURATION_S = 24.0
REFERENCE_FRICTION = 0.5  # friction of the shipped models' data and of the required error cut
REQUIRED_CUT = 0.25  # mpc must cut the mean post-kick error by this much at the reference friction


SweepJob = tuple[float, str, str, int, float]  # friction, operating point, policy, seed, duration s


def run_one(job: SweepJob, simulations: SimulationCache | None = None) -> dict:
    """One run of the sweep: falls and post-kick error (over the kicks inside the run).

    Each seed's kicks land at that seed's gait phases, as in Figure 6 (impulse_protocol.kick_times).
    """
    friction, point, policy, seed, duration_s = job
    command, axis = OPERATING_POINTS[point]
    overrides = {"disturbances": {"impulses": impulse_schedule(axis, seed)}, "robot": {"ground_friction": friction}}
    experiment = ExperimentRun(policy, constant_command(command), duration_s, seed, scenario_overrides=overrides)
    arrays, fell = run_experiment(experiment, simulations)
    error = kick_response(arrays, axis, kick_times(seed))["mean_avg"] if not fell else None
    fall_time = float(arrays["time_s"][-1]) if fell and len(arrays["time_s"]) else None
    return {"friction": friction, "point": point, "policy": policy, "seed": seed, "fell": fell,
            "fall_time_s": fall_time, "post_kick_error": error}


def run_sweep_batch(jobs: list[SweepJob]) -> list[dict]:
    """The runs of one worker task, on one reused simulation per scenario."""
    simulations = SimulationCache()
    return [run_one(job, simulations) for job in jobs]


def summarise(runs: list[dict]) -> dict:
    """Cells of the grid and the claims, computed from the runs."""
    cells = {}
    for run in runs:
        key = f"{run['friction']}/{run['point']}/{run['policy']}"
        cells.setdefault(key, []).append(run)
    grid = {}
    for key, members in cells.items():
        errors = [m["post_kick_error"] for m in members if m["post_kick_error"] is not None]
        grid[key] = {"runs": len(members), "falls": sum(m["fell"] for m in members),
                     "mean_post_kick_error": float(np.mean(errors)) if errors else None}
    violations = [f"{run['friction']}/{run['point']}/{run['policy']}/seed {run['seed']}" for run in runs
                  if run["policy"] in ADAPTING and run["fell"] and not _base_fell(runs, run)]
    cuts = {}
    for point in sorted({r["point"] for r in runs}):
        base = grid.get(f"{REFERENCE_FRICTION}/{point}/passthrough", {}).get("mean_post_kick_error")
        with_mpc = grid.get(f"{REFERENCE_FRICTION}/{point}/mpc", {}).get("mean_post_kick_error")
        cuts[point] = 1.0 - with_mpc / base if base and with_mpc is not None else None
    return {"grid": grid, "adaptation_never_falls_where_base_walks": not violations, "violations": violations,
            "reference_friction": REFERENCE_FRICTION, "mpc_post_kick_error_cut_at_reference": cuts,
            "required_cut_forward_trot": REQUIRED_CUT,
            "forward_trot_cut_holds": (cuts.get("forward_trot") or 0.0) >= REQUIRED_CUT}


def _base_fell(runs: list[dict], run: dict) -> bool:
    """Whether passthrough fell in the same friction, operating point and seed."""
    return any(r["fell"] for r in runs if r["policy"] == "passthrough" and r["friction"] == run["friction"]
               and r["point"] == run["point"] and r["seed"] == run["seed"])


def run(frictions=FRICTIONS, points=SWEEP_POINTS, policies=POLICIES, seeds: int = 3, workers: int | None = None,
        ray_address: str | None = None, duration_s: float = DURATION_S, out_dir: pathlib.Path = RESULTS,
        first_seed: int = 0, name: str = "friction_sweep") -> dict:
    """Run the sweep over seeds first_seed .. first_seed + seeds - 1; write <name>.json and .png, return the summary."""
    seed_list = list(range(first_seed, first_seed + seeds))
    block = provenance.record(seeds=seed_list)
    jobs = [(*cell, duration_s) for cell in itertools.product(frictions, points, policies, seed_list)]
    runs = parallel.run_jobs(run_sweep_batch, jobs, workers, ray_address)
    summary = {**summarise(runs), "seeds": seeds, "seed_list": seed_list, "duration_s": duration_s, "runs": runs,
               "provenance": block}
    provenance.write_json(summary, out_dir / f"{name}.json")
    plot(summary, list(frictions), list(points), list(policies), out_dir / f"{name}.png")
    return summary


def table(summary: dict) -> str:
    """The grid as a markdown table: falls over seeds and mean post-kick error (m/s) per cell, then the claims."""
    runs = summary["runs"]
    frictions = sorted({r["friction"] for r in runs})
    columns = [(p, q) for p in dict.fromkeys(r["point"] for r in runs) for q in dict.fromkeys(r["policy"] for r in runs)]
    lines = ["| friction | " + " | ".join(f"{p} {q}" for p, q in columns) + " |",
             "|---" * (len(columns) + 1) + "|"]
    for friction in frictions:
        cells = [summary["grid"].get(f"{friction}/{p}/{q}") for p, q in columns]
        lines.append(f"| {friction} | " + " | ".join(_cell(c) for c in cells) + " |")
    cuts = ", ".join(f"{point} {cut:.1%}" for point, cut in summary["mpc_post_kick_error_cut_at_reference"].items()
                     if cut is not None)
    lines.append(f"\nadaptation_never_falls_where_base_walks: {summary['adaptation_never_falls_where_base_walks']}"
                 f" (violations: {summary['violations'] or 'none'}); mpc post-kick error cut at friction "
                 f"{summary['reference_friction']}: {cuts}")
    return "\n".join(lines)


def _cell(cell: dict | None) -> str:
    """'falls/runs, error' of one cell."""
    if cell is None:
        return "-"
    error = cell["mean_post_kick_error"]
    return f"{cell['falls']}/{cell['runs']} falls, " + ("-" if error is None else f"{error:.3f}")


def plot(summary: dict, frictions: list, points: list, policies: list, path: pathlib.Path) -> None:
    """Per operating point: falls (bars) and mean post-kick error (lines) against friction."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, len(points), figsize=(6 * len(points), 7), squeeze=False, sharex=True)
    width = 0.8 / len(policies)
    for c, point in enumerate(points):
        for p, policy in enumerate(policies):
            cells = [summary["grid"].get(f"{f}/{point}/{policy}", {}) for f in frictions]
            x = np.arange(len(frictions)) + (p - (len(policies) - 1) / 2) * width
            axes[0, c].bar(x, [cell.get("falls", 0) for cell in cells], width, label=policy)
            errors = [cell.get("mean_post_kick_error") for cell in cells]
            axes[1, c].plot(np.arange(len(frictions)), [np.nan if e is None else e for e in errors], "o-", label=policy)
        axes[0, c].set_title(f"{point}: falls over {summary['seeds']} seeds")
        axes[0, c].set_ylim(0, summary["seeds"] + 0.5)
        axes[1, c].set_title(f"{point}: mean post-kick error (walking runs)")
        axes[1, c].set_xticks(np.arange(len(frictions)), [str(f) for f in frictions])
        axes[1, c].set_xlabel("ground friction")
        axes[0, c].legend()
        for r in range(2):
            axes[r, c].grid(alpha=0.3)
    axes[0, 0].set_ylabel("falls")
    axes[1, 0].set_ylabel("m/s")
    claim = summary["adaptation_never_falls_where_base_walks"]
    figure.suptitle(f"Friction sweep with Figure 6 kicks: adaptation never falls where the base walks: {claim}")
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="how many seeds")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="first seed; 3 runs the held-out seeds 3-5 that no parameter was chosen on")
    parser.add_argument("--name", default="friction_sweep", help="output file name, without .json/.png")
    parser.add_argument("--frictions", type=float, nargs="+", default=list(FRICTIONS))
    parser.add_argument("--points", nargs="+", default=list(SWEEP_POINTS), choices=sorted(OPERATING_POINTS))
    parser.add_argument("--policies", nargs="+", default=list(POLICIES))
    parser.add_argument("--duration", type=float, default=DURATION_S, help="seconds per run")
    parser.add_argument("--out-dir", type=pathlib.Path, default=RESULTS)
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    summary = run(frictions=tuple(args.frictions), points=tuple(args.points), policies=tuple(args.policies),
                  seeds=args.seeds, workers=args.workers, ray_address=args.ray, duration_s=args.duration,
                  out_dir=args.out_dir, first_seed=args.first_seed, name=args.name)
    print(table(summary))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("runs", "grid")}, indent=2))
    return 0 if summary["adaptation_never_falls_where_base_walks"] else 1


if __name__ == "__main__":
    sys.exit(main())
