"""Figure 2: sudden command changes; the MLP estimates the steady state and ignores the transient.

    python -m tools.paper.figure2 [--seeds 0 1 2]

The base controller alone (policy `mlp`: the shipped MLP's estimate, zero tapes) walks a staircase
of forward commands. Per seed and step, from the 50 Hz record:
- steady-state error: mean |v_ss_hat_x - v_x| (v_x the state estimate, the MLP's training target,
  gait oscillation included) over the settled part of each segment (``SETTLED_AFTER_S`` after its
  step until the next);
- overshoot: the largest excursion of the gait-averaged v_x (one gait period, 0.26 s) past the new
  command, in the direction of the step, within ``RESPONSE_S`` after the step, in m/s and as a share
  of the step;
- the MLP during that overshoot: mean |v_ss_hat_x - u_new| over the samples where the averaged v_x
  is past the new command, against the same mean for v_x itself;
- the whole transient (rise and overshoot), from ``MLP_WINDOW_S`` after the step (the MLP's history
  then holds only the new command) to ``RESPONSE_S``: mean distance of the gait-averaged estimate
  and of the gait-averaged v_x from the segment's settled v_x. The MLP ignores the transient when
  its distance is a small share of v_x's.
Estimates are gait-averaged too where compared with a level: the MLP reproduces the gait ripple on
purpose, and the ripple is not a deviation.
Writes `results/figure2.json` (with `claims`) and `results/figure2.png` (first seed).
"""

from __future__ import annotations

import pathlib
import sys
from dataclasses import dataclass

import numpy as np

from adapter.policy import OperatorSwitches
from common.timing import ADAPTER_PERIOD_S
from tools.pipeline import parallel, provenance
from tools.paper.claims import claim, over_seeds
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment_batch
from tools.paper.figure_cli import figure_main

RESULTS = pathlib.Path("results")
STEP_TIMES_S = (0.0, 4.0, 8.0, 12.0, 16.0)
FORWARD_MPS = (0.5, 1.0, 0.2, 1.2, 0.5)  # the command from each step time on
DURATION_S = 20.0
SETTLED_AFTER_S = 2.0  # s after a step before the segment counts as steady state
RESPONSE_S = 1.5  # s after a step searched for the overshoot
MLP_WINDOW_S = 0.1  # the MLP's history, H = 10 samples at 100 Hz
GAIT_PERIOD_S = 0.26  # trot period: the moving average that removes the gait ripple
PAPER_TEST_MAE = 0.0211  # paper Table 2, H = 10: test MAE of the MLP (m/s)
IGNORES_RATIO = 0.5  # the MLP ignores the transient: its deviation below half of v_x's during the overshoot


@dataclass(frozen=True)
class CommandSteps:
    """Forward command steps (picklable, so a run can go to a worker)."""

    times_s: tuple[float, ...] = STEP_TIMES_S
    forward_mps: tuple[float, ...] = FORWARD_MPS

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at time t."""
        index = int(np.searchsorted(self.times_s, t, side="right")) - 1
        return np.array([0.0, self.forward_mps[max(index, 0)], 0.0]), OperatorSwitches()


def gait_average(values: np.ndarray) -> np.ndarray:
    """Centred moving mean over one gait period of a 50 Hz signal (edges: the available samples)."""
    width = max(1, int(round(GAIT_PERIOD_S / ADAPTER_PERIOD_S)))
    kernel = np.ones(width)
    return np.convolve(values, kernel, mode="same") / np.convolve(np.ones_like(values), kernel, mode="same")


def step_scores(arrays: dict) -> list[dict]:
    """Steady-state error, overshoot and the MLP's deviation during it, for each step after the first."""
    t, v, raw_estimate = arrays["time_s"], arrays["v_vx"], arrays["vss_vx"]
    averaged, estimate = gait_average(v), gait_average(raw_estimate)
    ends = (*STEP_TIMES_S[1:], DURATION_S)
    scores = []
    for k in range(1, len(STEP_TIMES_S)):
        start, new, old = STEP_TIMES_S[k], FORWARD_MPS[k], FORWARD_MPS[k - 1]
        direction = np.sign(new - old)
        response = (t >= start) & (t < start + RESPONSE_S)
        excursion = direction * (averaged[response] - new)
        past = response.copy()
        past[response] = excursion > 0.0
        settled = (t >= start + SETTLED_AFTER_S) & (t < ends[k])
        level = float(v[settled].mean())
        transient = (t >= start + MLP_WINDOW_S) & (t < start + RESPONSE_S)
        scores.append({
            "time_s": start, "from_mps": old, "to_mps": new, "settled_velocity": level,
            "steady_state_error": float(np.mean(np.abs(raw_estimate[settled] - v[settled]))),
            "transient_velocity_deviation": float(np.mean(np.abs(averaged[transient] - level))),
            "transient_mlp_deviation": float(np.mean(np.abs(estimate[transient] - level))),
            "overshoot_mps": float(max(excursion.max(), 0.0)),
            "overshoot_share": float(max(excursion.max(), 0.0) / abs(new - old)),
            "overshoot_s": float(past.sum() * ADAPTER_PERIOD_S),
            "mlp_deviation_during_overshoot": float(np.mean(np.abs(estimate[past] - new))) if past.any() else 0.0,
            "velocity_deviation_during_overshoot": float(np.mean(np.abs(averaged[past] - new))) if past.any() else 0.0,
        })
    return scores


def _seed_summary(scores: list[dict]) -> dict:
    """Means over the steps of one seed; the ratio is taken over the steps that overshoot."""
    overshooting = [s for s in scores if s["overshoot_s"] > 0.0]
    ratio = (np.mean([s["mlp_deviation_during_overshoot"] for s in overshooting])
             / np.mean([s["velocity_deviation_during_overshoot"] for s in overshooting])) if overshooting else np.nan
    transient = (np.mean([s["transient_mlp_deviation"] for s in scores])
                 / np.mean([s["transient_velocity_deviation"] for s in scores]))
    return {"steady_state_error": float(np.mean([s["steady_state_error"] for s in scores])),
            "transient_mlp_over_velocity_deviation": float(transient),
            "overshoot_mps": float(np.mean([s["overshoot_mps"] for s in scores])),
            "steps_overshooting": len(overshooting), "steps": len(scores),
            "mlp_over_velocity_deviation": float(ratio)}


def _claims(summary: dict, steps: int) -> list[dict]:
    """Figure 2's statements, computed from the mean over seeds."""
    error, ratio = summary["steady_state_error"]["mean"], summary["mlp_over_velocity_deviation"]["mean"]
    overshooting = summary["steps_overshooting"]["min"]
    transient = summary["transient_mlp_over_velocity_deviation"]["mean"]
    return [
        claim("figure 2: MLP tracks the state estimate in steady state (mean |v_ss_hat_x - v_x|, m/s)",
              f"tracks it, gait oscillation included (test MAE {PAPER_TEST_MAE}, Table 2, H = 10)",
              error, error <= PAPER_TEST_MAE),
        claim("figure 2: the robot overshoots the command after each change (steps overshooting, fewest over seeds)",
              "the robot overshoots the command after command changes", f"{overshooting:.0f} of {steps}",
              overshooting == steps),
        claim("figure 2: MLP deviation from the new command during the overshoot, over v_x's",
              f"the MLP ignores the transient (ours: below {IGNORES_RATIO})", ratio, ratio < IGNORES_RATIO),
        claim("figure 2: MLP distance from the settled v_x during the whole transient, over v_x's",
              f"the MLP ignores the transient (ours: below {IGNORES_RATIO})", transient, transient < IGNORES_RATIO),
    ]


def run(seeds: list[int], workers: int | None = None, ray_address: str | None = None,
        out_dir: pathlib.Path = RESULTS) -> dict:
    """Figure 2 over ``seeds``; writes and returns results/figure2.json's content."""
    block = provenance.record(seeds=seeds)
    runs = [ExperimentRun("mlp", CommandSteps(), DURATION_S, seed) for seed in seeds]
    outputs = parallel.run_jobs(run_experiment_batch, runs, workers, ray_address)
    per_seed = [step_scores(arrays) for arrays, _ in outputs]
    summaries = [_seed_summary(scores) for scores in per_seed]
    summary = {key: over_seeds([s[key] for s in summaries]) for key in summaries[0]}
    result = {"seeds": list(seeds), "step_times_s": STEP_TIMES_S, "forward_mps": FORWARD_MPS,
              "settled_after_s": SETTLED_AFTER_S, "response_s": RESPONSE_S, "policy": "mlp",
              "falls": sum(fell for _, fell in outputs), "summary": summary, "per_seed_steps": per_seed,
              "claims": _claims(summary, len(per_seed[0])), "provenance": block}
    provenance.write_json(result, out_dir / "figure2.json")
    _plot(outputs[0][0], out_dir / "figure2.png")
    return result


def _plot(arrays: dict, path: pathlib.Path) -> None:
    """Forward velocity, MLP estimate and command on one axis, as the paper's Figure 2."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(11, 4))
    t = arrays["time_s"]
    ax.plot(t, arrays["v_vx"], color="tab:blue", lw=0.8, label="forward velocity v_x (state estimate)")
    ax.plot(t, arrays["vss_vx"], color="tab:orange", lw=1.0, label="MLP steady-state estimate")
    ax.step(t, arrays["u_vx"], where="post", color="tab:green", lw=1.2, label="command")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("forward velocity (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title("Sudden command changes: the MLP estimates the steady state and ignores the transient")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    return figure_main(__doc__.splitlines()[0], run, argv)


if __name__ == "__main__":
    sys.exit(main())
