"""Finetuning that does no harm: forward trot at 1 m/s, undisturbed and under a steady 2 kg load.

    python -m tools.paper.finetune_check [--seeds 0 1 2] [--duration 60]

Runs `passthrough`, `mpc`, `mpc+finetune` (shipped models, default policy settings) and
`mpc+finetune` as it was before the nominal reference (executed pairing, learned reference) for
``--duration`` s on each seed, undisturbed and with 2 kg added to the trunk (its CoM, so a steady
load that the base controller's lumped 9 kg model does not know), and scores each run by its mean
speed error |true v_x - u_x| after the start-up (t >= 2 s). A diagnosis shows the drift the
finetuning had and which part of the fix removes what: `mpc+finetune` with the harm guard off (so
its start-up hold does not hide the drift) with the old finetuning (features of the operator's
command, learning from the first tick), with each part of the first fix alone, the previous default
and the present one. Writes `results/finetune.json` (with its `claims`) and `results/finetune.png`.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

from tools.pipeline import parallel, provenance
from tools.paper.claims import claim, over_seeds
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment_batch

RESULTS = pathlib.Path("results")
COMMAND = (0.0, 1.0, 0.0)  # forward 1 m/s
SETTLED_AFTER_S = 2.0  # s: the start-up (stand to 1 m/s) is not scored
PAYLOAD_KG = 2.0
TRUNK_MASS_KG = 3.3  # config/robot.yaml body.mass_kg
CONDITIONS = {"undisturbed": {}, "payload_2kg": {"robot": {"body": {"mass_kg": TRUNK_MASS_KG + PAYLOAD_KG}}}}
PREVIOUS_DEFAULT = {"reference": "learned", "mlp_filter": {"regressor": "executed"}}  # before the nominal reference
POLICY_CASES = {"passthrough": ("passthrough", None), "mpc": ("mpc", None), "mpc+finetune": ("mpc+finetune", None),
                "mpc+finetune_learned_reference": ("mpc+finetune", PREVIOUS_DEFAULT)}  # column -> (policy, config)
POLICIES = tuple(POLICY_CASES)
NO_HARM_MARGIN_MPS = 0.02  # issue 9: undisturbed mpc+finetune within this of passthrough
DIAGNOSIS_S = 40.0
GUARD_OFF = {"harm_guard": {"enabled": False}}
LEARNED = {"reference": "learned"}  # the MPC regulates to the learnt steady state, as before the nominal reference
DIAGNOSIS = {  # the first fix's two parts, each alone (pairing: regressor; settling gate: settle_s), then the second
    "old": {**GUARD_OFF, **LEARNED, "mlp_filter": {"regressor": "operator", "settle_s": 0.0}},
    "executed_pairing_only": {**GUARD_OFF, **LEARNED, "mlp_filter": {"regressor": "executed", "settle_s": 0.0}},
    "settling_gate_only": {**GUARD_OFF, **LEARNED, "mlp_filter": {"regressor": "operator"}},
    "previous_default": {**GUARD_OFF, **PREVIOUS_DEFAULT},  # executed pairing, settling gate, learned reference
    "old_with_nominal_reference": {**GUARD_OFF, "mlp_filter": {"regressor": "operator", "settle_s": 0.0}},
    "new": GUARD_OFF,  # compensated pairing, settling gate, nominal reference
}
LATE_AFTER_S = 20.0  # s: the diagnosis also scores the late part, where a learnt transient has had time to decay


LOAD_REASON = ("the finetuned MLP has learnt the loaded robot's steady state and the DMDc-MPC does not bring the "
               "robot back to the nominal one (docs/notes/finetuning.md)")


def speed_error(arrays: dict) -> dict:
    """Mean |true v_x - u_x| and mean signed error after the start-up, and the mean du_x played."""
    settled = arrays["time_s"] >= SETTLED_AFTER_S
    error = arrays["true_vx"][settled] - arrays["u_vx"][settled]
    late = arrays["time_s"][settled] >= LATE_AFTER_S
    return {"mean_abs": float(np.mean(np.abs(error))), "mean_signed": float(np.mean(error)),
            "mean_abs_late": float(np.mean(np.abs(error[late]))) if late.any() else float("nan"),
            "mean_du_vx": float(np.mean(arrays["du_vx"][settled])),
            "mean_vss_vx": float(np.mean(arrays["vss_vx"][settled]))}


def _runs(seeds: list[int], duration_s: float) -> list[tuple[tuple, ExperimentRun]]:
    """Every (case key, run) of the check."""
    cases = [((condition, column, seed), ExperimentRun(policy, constant_command(COMMAND), duration_s, seed,
                                                        scenario_overrides=CONDITIONS[condition], policy_config=config))
             for condition in CONDITIONS for column, (policy, config) in POLICY_CASES.items() for seed in seeds]
    cases += [(("diagnosis", name, seed), ExperimentRun("mpc+finetune", constant_command(COMMAND), DIAGNOSIS_S,
                                                         seed, policy_config=config))
              for name, config in DIAGNOSIS.items() for seed in seeds]
    return cases


def _claims(table: dict) -> list[dict]:
    """The issue's two requirements (not claims of the paper), computed from the mean over seeds."""
    free, load = table["undisturbed"], table["payload_2kg"]
    gap = free["mpc+finetune"]["mean_abs"]["mean"] - free["passthrough"]["mean_abs"]["mean"]
    load_vs_mpc = load["mpc+finetune"]["mean_abs"]["mean"] - load["mpc"]["mean_abs"]["mean"]
    load_vs_base = load["mpc+finetune"]["mean_abs"]["mean"] - load["passthrough"]["mean_abs"]["mean"]
    not_paper = "not in the paper (issue 9 requirement)"
    return [
        claim("finetune: undisturbed speed error of mpc+finetune minus passthrough's (m/s)",
              f"{not_paper}: at most {NO_HARM_MARGIN_MPS}", gap, gap <= NO_HARM_MARGIN_MPS),
        claim("finetune: 2 kg load, speed error of mpc+finetune minus mpc's (m/s)",
              f"{not_paper}: at most 0 (no worse than mpc)", load_vs_mpc, load_vs_mpc <= 0.0,
              "" if load_vs_mpc <= 0.0 else LOAD_REASON),
        claim("finetune: 2 kg load, speed error of mpc+finetune minus passthrough's (m/s)",
              f"{not_paper}: at most 0 (no worse than no adaptation)", load_vs_base, load_vs_base <= 0.0),
    ]


def run(seeds: list[int], duration_s: float = 60.0, workers: int | None = None,
        ray_address: str | None = None, out_dir: pathlib.Path = RESULTS) -> dict:
    """Run the check over ``seeds``; write and return results/finetune.json's content."""
    block = provenance.record(seeds=seeds)
    keys, runs = zip(*_runs(seeds, duration_s))
    outputs = dict(zip(keys, parallel.run_jobs(run_experiment_batch, list(runs), workers, ray_address)))
    table: dict = {}
    for condition in [*CONDITIONS, "diagnosis"]:
        names = POLICIES if condition != "diagnosis" else tuple(DIAGNOSIS)
        table[condition] = {}
        for name in names:
            scores = [speed_error(outputs[(condition, name, seed)][0]) for seed in seeds]
            falls = sum(outputs[(condition, name, seed)][1] for seed in seeds)
            table[condition][name] = {"falls": falls, "per_seed": scores,
                                      **{key: over_seeds([s[key] for s in scores]) for key in scores[0]
                                         if np.isfinite(scores[0][key])}}
    result = {"command": list(COMMAND), "duration_s": duration_s, "diagnosis_duration_s": DIAGNOSIS_S,
              "payload_kg": PAYLOAD_KG, "seeds": list(seeds), "speed_error": table, "claims": _claims(table),
              "provenance": block}
    provenance.write_json(result, out_dir / "finetune.json")
    _plot({key[:2]: arrays for key, (arrays, _) in outputs.items() if key[2] == seeds[0]}, out_dir / "finetune.png")
    return result


def _plot(curves: dict, path: pathlib.Path) -> None:
    """True v_x of each policy and condition, and the diagnosis pair, for the first seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(16, 4.5), sharey=True)
    panels = [("undisturbed", POLICIES), ("payload_2kg", POLICIES), ("diagnosis", tuple(DIAGNOSIS))]
    for ax, (condition, names) in zip(axes, panels):
        for name in names:
            arrays = curves[(condition, name)]
            ax.plot(arrays["time_s"], _smooth(arrays["true_vx"]), lw=1.0, label=name)
        ax.axhline(COMMAND[1], color="gray", ls="--", lw=0.8)
        ax.set_title(condition if condition != "diagnosis" else "mpc+finetune, harm guard off")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    axes[0].set_ylabel("true v_x, 0.5 s mean (m/s)")
    axes[0].set_ylim(0.8, 1.05)
    figure.suptitle("Forward trot at 1 m/s: finetuning against the base controller and the pretrained MPC")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def _smooth(values: np.ndarray, width: int = 25) -> np.ndarray:
    """Centred 0.5 s moving mean of a 50 Hz signal (gait ripple removed for the plot)."""
    kernel = np.ones(width)
    return np.convolve(values, kernel, mode="same") / np.convolve(np.ones_like(values), kernel, mode="same")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--duration", type=float, default=60.0, help="s of each scored run")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.duration, args.workers, args.ray)
    for record in result["claims"]:
        print(f"{record['name']}: {record['ours']:+.4f} ({record['paper']}) holds={record['holds']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
