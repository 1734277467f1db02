"""Figure 7 of the paper in simulation: the box of water, sudden lateral commands, sway with and without adaptation.

    python -m tools.paper.figure7 --seeds 0 1 2          # writes results/water.json and results/water.png

The robot trots in place and at 0.8 m/s forward (the paper's experiments a, b, d, e and c, f) with
the box of water of ``config/scenarios/water_box.yaml``; a 0.5 s lateral command pulse comes at 5,
10, 15 and 20 s. Each run is scored on the lateral tracking error e = v_y (ground truth) - u_y:

- the paper's curve: |e| averaged over a trailing 0.5 s window, its mean over the 2.5 s after each pulse;
- the sway: e band-passed around the box's lateral sloshing frequency, its envelope (Hilbert), and
  per pulse, from 1 s after the pulse ends (when the robot is back at the command): the sway
  amplitude (mean envelope 1-3 s after the pulse ends), how long after the pulse the envelope stays
  above a threshold (twice the envelope of the undisturbed trot, and at least 5 mm/s) and the
  envelope's decay time constant (log-linear fit, 1-3 s). The undisturbed trot is a third run per seed
  and condition, without pulses, scored over the same times (``floor="undisturbed_run"``): before the
  first pulse the water still sloshes from the start (the robot accelerating to 0.8 m/s), which made
  the earlier floor (``floor="before_first_pulse"``, 2-4 s of the run without adaptation) over 3x too high.
  ``--measure previous`` gives the earlier measure (that floor and the wider band, BAND_WIDE).

Claims (tools/paper/claims.py), per condition, on the mean over seeds and pulses: without adaptation the
sway lasts at least 2 s after a pulse; with adaptation its amplitude is lower; with adaptation the
paper's 0.5 s averaged error is lower. ``water_on_robot`` (tools/paper/slosh_on_robot.py) says how fast the
water itself stops sloshing on the robot, against the box alone.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from dataclasses import dataclass

import numpy as np

from adapter.policy import OperatorSwitches
from robot_sim.payload import slosh_model
from robot_sim.scenario import load_scenario
from tools.pipeline import parallel, provenance
from tools.paper.claims import claim, over_seeds
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment_batch
from tools.paper.figure7_sway import (AVERAGING_WINDOW_S, DURATION_S, MEASURES, PULSE_TIMES_S, PULSE_WIDTH_S, RETURN_S,
                                     THRESHOLD_MIN_MPS, THRESHOLD_OVER_FLOOR, UNDISTURBED, score_run, sway_envelope,
                                     sway_threshold, trailing_mean)
from tools.paper.slosh_on_robot import water_decay

SCENARIO = "config/scenarios/water_box.yaml"
RESULTS = pathlib.Path("results")
PULSE_VY_MPS = 0.4
CONDITIONS = {"standing": 0.0, "forward_0.8": 0.8}  # forward command, m/s
LABELS = ("without", "with")
CLAIM_SWAY_S = 2.0
TUNING_NOTE = ("the adaptation's command-change slew rate (0.5 m/s^2) was chosen on seed 0 of this box: judged on "
               "other boxes and unseen seeds in Figure 7 validation (tools.paper.figure7_validation)")
FLOOR_TEXT = {"undisturbed_run": "a run without pulses, same times", "before_first_pulse": "2-4 s, before the first pulse"}


@dataclass(frozen=True)
class LateralPulses:
    """A forward command with a lateral velocity pulse of ``PULSE_WIDTH_S`` at each of ``PULSE_TIMES_S``."""

    forward_mps: float
    lateral_mps: float = PULSE_VY_MPS

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at time t."""
        in_pulse = any(k <= t < k + PULSE_WIDTH_S for k in PULSE_TIMES_S)
        return np.array([0.0, self.forward_mps, self.lateral_mps if in_pulse else 0.0]), OperatorSwitches()


def sloshing_frequency_hz(scenario_path: str = SCENARIO) -> float:
    """Lateral first-mode frequency of the box in the scenario (robot_sim/payload.py)."""
    box = load_scenario(scenario_path).disturbances.water_box
    if not box.enabled:
        raise ValueError(f"{scenario_path}: the water box is not enabled; Figure 7 needs it")
    return slosh_model(box).mode_y.frequency_hz


def _runs(seeds: list[int], policy: str, scenario_path: str, lateral_mps: float) -> list[tuple]:
    """(seed, condition, label) keys and their runs, in one order."""
    keys = [(seed, name, label) for seed in seeds for name in CONDITIONS for label in (*LABELS, UNDISTURBED)]
    runs = [ExperimentRun(policy if label == "with" else "passthrough",
                          LateralPulses(CONDITIONS[name], 0.0 if label == UNDISTURBED else lateral_mps),
                          DURATION_S, seed, scenario_path)
            for seed, name, label in keys]
    return list(zip(keys, runs))


def _summary(scores: list[dict], falls: int) -> dict:
    """Over seeds: falls and the sway numbers of the runs that walked."""
    walked = [s for s in scores if not s["fell"]]
    summary = {"falls": falls, "runs": len(scores)}
    for key in ("amplitude_mps", "sway_s", "decay_time_constant_s", "mean_error_after_pulse"):
        values = [s[key] for s in walked if s[key] is not None]
        summary[key] = over_seeds(values) if values else None
    return summary


def _claims(conditions: dict, floor_source: str = "undisturbed_run") -> list[dict]:
    """The paper's two Figure 7 statements, per condition, computed from the summaries."""
    claims = []
    for name, row in conditions.items():
        without, with_ = row["without"], row["with"]
        if without["sway_s"] is None or with_["amplitude_mps"] is None:
            claims.append(claim(f"{name}: sway measurable", "robot swayed after each pulse", "every run fell", False))
            continue
        sway = without["sway_s"]["mean"]
        claims.append(claim(
            f"{name}: sway lasts at least {CLAIM_SWAY_S:g} s after a lateral pulse without adaptation",
            "robot swayed back and forth after the perturbation (Fig. 7 a-c)", sway, sway >= CLAIM_SWAY_S,
            f"mean over seeds and pulses of the time the sway envelope stays above {THRESHOLD_OVER_FLOOR:g}x "
            f"the undisturbed trot's ({FLOOR_TEXT[floor_source]}; at least {THRESHOLD_MIN_MPS * 1000:g} mm/s; "
            f"{RETURN_S:g} s: below it once the robot is back at the command); "
            f"{without['falls']} of {without['runs']} runs fell",
            f"ours: {CLAIM_SWAY_S:g} s, for the paper's words (swayed back and forth after the perturbation)"))
        ours = with_["amplitude_mps"]["mean"] / without["amplitude_mps"]["mean"]
        claims.append(claim(
            f"{name}: sway amplitude lower with adaptation", "oscillations smaller with adaptation (Fig. 7 d-f)",
            ours, ours < 1.0, "ratio with/without of the mean sway envelope 1-3 s after each pulse, mean over seeds; "
            f"{TUNING_NOTE}", "the paper's words (smaller): a ratio below 1"))
        ours = with_["mean_error_after_pulse"]["mean"] / without["mean_error_after_pulse"]["mean"]
        claims.append(claim(
            f"{name}: 0.5 s averaged tracking error after a pulse lower with adaptation",
            "tracking error (0.5 s average) smaller with adaptation (Fig. 7)", ours, ours < 1.0,
            "ratio with/without of the mean of |v_y - u_y| averaged over 0.5 s, 0-2.5 s after each pulse; "
            f"{TUNING_NOTE}", "the paper's words (smaller): a ratio below 1"))
    return claims


def run(seeds: list[int], policy: str = "mpc", scenario_path: str = SCENARIO, lateral_mps: float = PULSE_VY_MPS,
        workers: int | None = None, ray_address: str | None = None,
        plot_path: pathlib.Path | None = RESULTS / "water.png", measure: str = "current") -> dict:
    """Figure 7 over ``seeds``: scores per run, summaries over seeds, claims; draws ``plot_path``."""
    if not seeds:
        raise ValueError("Figure 7 needs at least one seed, e.g. --seeds 0 1 2")
    if measure not in MEASURES:
        raise ValueError(f"unknown sway measure {measure!r}; known: {', '.join(MEASURES)}")
    block = provenance.record(seeds=seeds, configs=[scenario_path])
    band = MEASURES[measure][1]
    frequency = sloshing_frequency_hz(scenario_path)
    keyed = _runs(list(seeds), policy, scenario_path, lateral_mps)
    outputs = dict(zip([k for k, _ in keyed], parallel.run_jobs(run_experiment_batch, [r for _, r in keyed],
                                                                workers, ray_address)))
    conditions, curves = {}, {}
    for name in CONDITIONS:
        scores = {label: [] for label in LABELS}
        for seed in seeds:
            threshold = sway_threshold(outputs, seed, name, frequency, measure)
            for label in LABELS:
                arrays, fell = outputs[(seed, name, label)]
                scores[label].append({"seed": seed, "fell": fell, "threshold_mps": threshold,
                                      **score_run(arrays, frequency, threshold, band)})
                curves.setdefault((name, label), (arrays, threshold))
        conditions[name] = {label: {**_summary(scores[label], sum(s["fell"] for s in scores[label])),
                                    "per_seed": scores[label]} for label in LABELS}
    result = {"figure": "Figure 7: box of water", "policy": policy, "seeds": list(seeds),
              "setup": {**_setup(scenario_path, lateral_mps), "sway_measure": measure,
                        "sway_floor": MEASURES[measure][0],
                        "sway_band_hz": [(1 - band[0]) * frequency, (1 + band[0]) * frequency],
                        "sway_band_order": band[1]},
              "conditions": conditions, "claims": _claims(conditions, MEASURES[measure][0]),
              "water_on_robot": water_decay(scenario_path, seeds[0], lateral_mps), "provenance": block}
    if plot_path is not None:
        _plot(curves, frequency, plot_path, band)
    return result


def _setup(scenario_path: str, lateral_mps: float) -> dict:
    """The box and the pulses, as simulated."""
    box = load_scenario(scenario_path).disturbances.water_box
    model = slosh_model(box)
    return {"scenario": scenario_path, "pulse_vy_mps": lateral_mps, "pulse_width_s": PULSE_WIDTH_S,
            "pulse_times_s": list(PULSE_TIMES_S), "box_inner_m": [box.inner_length_m, box.inner_width_m],
            "fill_depth_m": box.fill_depth_m, "water_kg": model.water_mass_kg,
            "payload_kg": model.water_mass_kg + box.container_mass_kg, "slosh_kg": model.slosh_mass_kg,
            "slosh_x_hz": model.mode_x.frequency_hz, "slosh_y_hz": model.mode_y.frequency_hz,
            "damping_ratio": box.damping_ratio}


def _plot(curves: dict, frequency_hz: float, path: pathlib.Path, band: tuple[float, int]) -> None:
    """Rows without / with adaptation, a column per condition: the paper's averaged error, the sway, the command."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, len(CONDITIONS), figsize=(6 * len(CONDITIONS), 6.5), sharex=True, squeeze=False)
    for c, name in enumerate(CONDITIONS):
        for r, label in enumerate(LABELS):
            arrays, threshold = curves[(name, label)]
            t, error = arrays["time_s"], arrays["true_vy"] - arrays["u_vy"]
            ax = axes[r, c]
            ax.set_yscale("log")
            ax.set_ylim(1e-3, 0.5)
            ax.plot(t, trailing_mean(np.abs(error), AVERAGING_WINDOW_S), color="tab:blue", lw=0.9,
                    label="|v_y - u_y|, 0.5 s mean")
            ax.plot(t, sway_envelope(t, error, frequency_hz, band), color="tab:green", lw=0.9,
                    label=f"sway envelope ({(1 - band[0]) * frequency_hz:.1f}-{(1 + band[0]) * frequency_hz:.1f} Hz)")
            ax.axhline(threshold, color="gray", ls="--", lw=0.8, label="sway threshold")
            command = ax.twinx()
            command.plot(t, arrays["u_vy"], color="tab:orange", lw=0.8)
            command.set_ylim(-0.05, 1.0)
            command.set_ylabel("u_y command (m/s)", color="tab:orange")
            ax.set_title(f"{name}, {label} adaptation")
            ax.grid(alpha=0.3)
        axes[1, c].set_xlabel("time (s)")
    for r in range(2):
        axes[r, 0].set_ylabel("lateral error (m/s, log)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    figure.suptitle("Box of water, lateral command pulses: without (top) and with (bottom) adaptation, first seed")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: run Figure 7 and write results/water.json and results/water.png."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--policy", default="mpc", help="policy for the runs with adaptation")
    parser.add_argument("--scenario", default=SCENARIO)
    parser.add_argument("--pulse", type=float, default=PULSE_VY_MPS, help="lateral pulse, m/s")
    parser.add_argument("--output", type=pathlib.Path, default=RESULTS / "water.json")
    parser.add_argument("--measure", choices=sorted(MEASURES), default="current",
                        help="sway floor and band: current (undisturbed run, narrow band) or previous")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.policy, args.scenario, args.pulse, args.workers, args.ray,
                 args.output.with_suffix(".png"), args.measure)
    provenance.write_json(result, args.output)
    for record in result["claims"]:
        print(f"{record['name']}: {record['ours']:.3g} holds={record['holds']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
