"""Figure 4, time-varying gravity, twice: at the paper's literal MLP filter noise and matched to its behaviour.

    python -m tools.paper.experiments gravity          # seed 0 (the experiments tool)
    python -m tools.paper.figure4 --seeds 0 1 2        # every seed, with the claims

g = [0, 1.5 sin(2 pi t / 3), -9.81] m/s^2, forward 1 m/s; MLP finetuning from 10 s, DMDc-MPC with
DMDc updates from 20 s (``GravitySchedule``). Per seed five runs: the base
controller alone (`passthrough`), `mpc+finetune` at the paper's R1 = 1e-3, R2 = 1e3 ("literal")
and with R2 chosen so that the steady-state filter follows ``MATCHED_FRACTION`` of the sway on our
feature scale ("matched", `adapter.rls.tracking_measurement_noise`; the feature energy |psi|^2 is
measured in the literal runs), both with the default pairing and reference (compensated, nominal);
and two matched variants: the paper's pairing (operator command), and the previous default
(executed pairing, learned reference). A probe around the policy records, at every update, psi^T K
(the share of the residual corrected) next to ||K||, and the MLP's lateral estimates and du_ss.

Scores, over 25-40 s (the MPC on since 20 s, its switch-on transient past), and the tracking
also over 15-20 s (finetuning alone, the MPC still off):
- tracking, the claim's measure: over 15-20 s, with the MPC off, every pairing fits the estimate to
  the state estimate v, so the sway amplitude of the estimate the update fits over that of v is one
  measure for every run (literal and matched R2 alike); it must lie within CLAIM_TRACKING of 1 on
  either side, so that over-following fails too. Beside it: the complex following error
  |P_estimate - P_v| / |P_v| (phase and amplitude) and the same ratio against the true v_y (the
  ground truth sway). (A least-squares sinusoid at the sway frequency, ``sway_phasor``.)
- tracking against the fit target, 25-40 s (the earlier claim, a second labelled figure): with the
  compensated pairing the fit target is v less the tape's pretrained effect, which the matched R2
  was derived to follow at 90 %, so that claim checks the filter against its own design.
- sway cut: 1 - RMS(true v_y) / RMS(true v_y of the base controller, same seed, same window).
"""

from __future__ import annotations

import pathlib
import sys
from dataclasses import dataclass

import numpy as np

from adapter.mlp_finetune import PAPER_MLP_MEASUREMENT_NOISE, PAPER_MLP_PROCESS_NOISE
from adapter.policy import OperatorSwitches, make_policy
from adapter.rls import steady_state_correction, tracked_fraction, tracking_measurement_noise
from common.timing import ADAPTER_PERIOD_S
from robot_sim.batch import SimulationCache
from robot_sim.scenario import load_scenario
from tools.pipeline import parallel, provenance
from tools.paper.claims import over_seeds
from tools.paper.figure4_claims import RUN_SETTINGS, _claims
from tools.pipeline.closed_loop import run_closed_loop
from tools.pipeline.experiment_runs import ExperimentRun
from tools.paper.figure_cli import figure_main

RESULTS = pathlib.Path("results")
SCENARIO = "config/scenarios/gravity_fig4.yaml"
DURATION_S = 40.0
SWAY_HZ = 1.0 / 3.0  # g_y period 3 s
LATERAL = 2  # index of v_y in [omega_z, v_x, v_y]
MATCHED_FRACTION = 0.9  # share of the sway the matched filter follows in steady state (the paper's figure)
WINDOWS = {"base_only": (5.0, 10.0), "mlp_finetune": (15.0, 20.0), "adapting": (25.0, 40.0)}
FINETUNE_FROM_S = 10.0
FOLLOW = {"follow_switches": True}
MATCHED_RUNS = [name for name in RUN_SETTINGS if name != "literal"]


PROBE_COLUMNS = ("mlp_correction", "mlp_feature_energy", "dmdc_correction", "vss_operator_vy", "vss_executed_vy",
                 "offset_vy", "vss_fitted_vy", "fit_target_vy")


class FilterProbe:
    """A framework policy that also records each tick's filter figures (psi^T K, |psi|^2: NaN without an update)
    and the MLP's lateral estimates for the operator's and the executed command, and du_ss."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.rows: list[tuple[float, ...]] = []

    def reset(self) -> None:
        """Reset the policy and the recorded rows."""
        self.policy.reset()
        self.rows = []

    def act(self, observation):
        """The policy's answer; records what its filters did in this tick."""
        mlp, dmdc = self.policy.mlp.filter, self.policy.dmdc_filter
        mlp_before, dmdc_before = mlp.num_updates, dmdc.num_updates
        output = self.policy.act(observation)
        mlp_new, dmdc_new = mlp.num_updates > mlp_before, dmdc.num_updates > dmdc_before
        estimates = self.policy.steady_state_estimates(observation)
        lateral = ((np.nan,) * 5 if estimates is None else
                   tuple(getattr(estimates, name)[LATERAL]
                         for name in ("operator", "executed", "offset", "fitted", "fit_target")))
        self.rows.append((mlp.last_correction_fraction if mlp_new else np.nan,
                          mlp.last_feature_energy if mlp_new else np.nan,
                          dmdc.last_correction_fraction if dmdc_new else np.nan, *lateral))
        return output


@dataclass(frozen=True)
class GravitySchedule:
    """Figure 4: 1 m/s forward; MLP finetuning from 10 s, DMDc-MPC with DMDc finetuning from 20 s."""

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at time t."""
        return np.array([0.0, 1.0, 0.0]), OperatorSwitches(adaptation_enable=t >= 20.0, mlp_finetune=t >= 10.0,
                                                           dmdc_finetune=t >= 20.0)


def run_probed_batch(runs: list[ExperimentRun]) -> list[tuple[dict, bool]]:
    """Gravity runs in one worker; the framework's runs carry the probe's columns."""
    simulations, results = SimulationCache(), []
    for run in runs:
        sim, _ = simulations.start(load_scenario(run.scenario_path, overrides=run.scenario_overrides), run.seed)
        policy = make_policy(run.policy_name, run.policy_config)
        probe = FilterProbe(policy) if run.policy_name != "passthrough" else None
        record, fell = run_closed_loop(sim, probe or policy, run.schedule, run.duration_s)
        arrays = record.arrays()
        if probe is not None:
            columns = np.array(probe.rows, dtype=float).reshape(-1, len(PROBE_COLUMNS))
            for i, name in enumerate(PROBE_COLUMNS):
                arrays[name] = columns[: len(arrays["time_s"]), i]
        results.append((arrays, fell))
    return results


def _run(policy: str, seed: int, config: dict | None) -> ExperimentRun:
    return ExperimentRun(policy, GravitySchedule(), DURATION_S, seed, SCENARIO, policy_config=config)


def _mlp_filter(measurement_noise: float, regressor: str, reference: str = "nominal") -> dict:
    return {**FOLLOW, "reference": reference,
            "mlp_filter": {"measurement_noise": measurement_noise, "regressor": regressor}}


def _window(arrays: dict, start: float, stop: float) -> np.ndarray:
    return (arrays["time_s"] >= start) & (arrays["time_s"] < stop)


def sway_phasor(arrays: dict, name: str, start: float, stop: float) -> complex:
    """Complex amplitude of ``name`` at the sway frequency over [start, stop) (least squares, with an offset)."""
    window = _window(arrays, start, stop)
    t = arrays["time_s"][window]
    basis = np.column_stack([np.cos(2 * np.pi * SWAY_HZ * t), np.sin(2 * np.pi * SWAY_HZ * t), np.ones_like(t)])
    cosine, sine, _ = np.linalg.lstsq(basis, arrays[name][window], rcond=None)[0]
    return complex(cosine, sine)


def _rms(arrays: dict, name: str, start: float, stop: float) -> float:
    return float(np.sqrt(np.mean(arrays[name][_window(arrays, start, stop)] ** 2)))


def _nanmedian(arrays: dict, name: str, start: float, stop: float) -> float:
    values = arrays[name][_window(arrays, start, stop)]
    return float(np.nanmedian(values)) if np.isfinite(values).any() else 0.0


def _tracking(arrays: dict, name: str, start: float, stop: float, target: str = "v_vy") -> float:
    return abs(sway_phasor(arrays, name, start, stop)) / abs(sway_phasor(arrays, target, start, stop))


def score(arrays: dict, base: dict) -> dict:
    """Tracking, sway cut and filter figures of one framework run against the base run of its seed.

    Tracking: the sway of the estimate the MLP update fits over that of what it fits it to (the state
    estimate v; with the compensated pairing v less the tape's pretrained effect, adapter.mlp_finetune).
    Also: the operator command's estimate over the state estimate (the measure before the pairing was
    chosen) and over the base controller's state-estimate sway (how much of the disturbance it shows).
    """
    start, stop = WINDOWS["adapting"]
    estimate = sway_phasor(arrays, "vss_fitted_vy", start, stop)
    before = WINDOWS["mlp_finetune"]
    v_phasor = sway_phasor(arrays, "v_vy", *before)
    result = {
        "tracking_before_mpc_vs_state_estimate": _tracking(arrays, "vss_fitted_vy", *before),
        "following_error_before_mpc": abs(sway_phasor(arrays, "vss_fitted_vy", *before) - v_phasor) / abs(v_phasor),
        "tracking_before_mpc_vs_true": _tracking(arrays, "vss_fitted_vy", *before, "true_vy"),
        "tracking_vs_fit_target": _tracking(arrays, "vss_fitted_vy", start, stop, "fit_target_vy"),
        "tracking_before_mpc_vs_fit_target": _tracking(arrays, "vss_fitted_vy", *before, "fit_target_vy"),
        "fitted_estimate_tracking_vs_state_estimate": _tracking(arrays, "vss_fitted_vy", start, stop),
        "tracking_vs_true": abs(estimate) / abs(sway_phasor(arrays, "true_vy", start, stop)),
        "operator_estimate_tracking_vs_state_estimate": _tracking(arrays, "vss_operator_vy", start, stop),
        "operator_estimate_over_base_state_estimate_sway": (abs(sway_phasor(arrays, "vss_operator_vy", start, stop))
                                                            / abs(sway_phasor(base, "v_vy", start, stop))),
        "sway_rms": _rms(arrays, "true_vy", start, stop),
        "base_sway_rms": _rms(base, "true_vy", start, stop),
        "state_estimate_over_true_sway_base": (abs(sway_phasor(base, "v_vy", start, stop))
                                               / abs(sway_phasor(base, "true_vy", start, stop))),
    }
    result["sway_cut"] = 1.0 - result["sway_rms"] / result["base_sway_rms"]
    for phase, (a, b) in WINDOWS.items():
        result[f"sway_rms_{phase}"] = _rms(arrays, "true_vy", a, b)
        for figure in ("mlp_gain", "dmdc_gain", "mlp_correction", "dmdc_correction"):
            result[f"{figure}_median_{phase}"] = _nanmedian(arrays, figure, a, b)
    return result


def matched_setting(feature_energy: float) -> dict:
    """The matched R2 for the measured feature energy, with the derived per-update corrections."""
    noise = tracking_measurement_noise(feature_energy, PAPER_MLP_PROCESS_NOISE, SWAY_HZ, ADAPTER_PERIOD_S,
                                       MATCHED_FRACTION)
    literal_k = steady_state_correction(feature_energy, PAPER_MLP_PROCESS_NOISE, PAPER_MLP_MEASUREMENT_NOISE)
    matched_k = steady_state_correction(feature_energy, PAPER_MLP_PROCESS_NOISE, noise)
    return {"feature_energy": feature_energy, "process_noise": PAPER_MLP_PROCESS_NOISE,
            "measurement_noise_literal": PAPER_MLP_MEASUREMENT_NOISE, "measurement_noise_matched": noise,
            "noise_ratio_on_feature_scale_literal": feature_energy * PAPER_MLP_PROCESS_NOISE / PAPER_MLP_MEASUREMENT_NOISE,
            "noise_ratio_on_feature_scale_matched": feature_energy * PAPER_MLP_PROCESS_NOISE / noise,
            "predicted_correction_literal": literal_k, "predicted_correction_matched": matched_k,
            "predicted_tracking_literal": tracked_fraction(literal_k, SWAY_HZ, ADAPTER_PERIOD_S),
            "predicted_tracking_matched": tracked_fraction(matched_k, SWAY_HZ, ADAPTER_PERIOD_S)}


def run(seeds: list[int], workers: int | None = None, ray_address: str | None = None,
        out_dir: pathlib.Path = RESULTS) -> dict:
    """Figure 4 over ``seeds``; writes results/gravity.json (with ``claims``) and results/gravity.png."""
    block = provenance.record(seeds=seeds, configs=[SCENARIO])
    first = [_run("passthrough", seed, None) for seed in seeds]
    first += [_run("mpc+finetune", seed, _mlp_filter(PAPER_MLP_MEASUREMENT_NOISE, *RUN_SETTINGS["literal"]))
              for seed in seeds]
    outputs = parallel.run_jobs(run_probed_batch, first, workers, ray_address)
    base, literal = outputs[: len(seeds)], outputs[len(seeds):]
    energy = float(np.nanmean(np.concatenate([a["mlp_feature_energy"][a["time_s"] >= FINETUNE_FROM_S]
                                              for a, _ in literal])))
    setting = matched_setting(energy)
    second = [_run("mpc+finetune", seed, _mlp_filter(setting["measurement_noise_matched"], *RUN_SETTINGS[name]))
              for name in MATCHED_RUNS for seed in seeds]
    matched = parallel.run_jobs(run_probed_batch, second, workers, ray_address)
    runs = {"literal": literal, **{name: matched[i * len(seeds): (i + 1) * len(seeds)]
                                   for i, name in enumerate(MATCHED_RUNS)}}
    per_seed = {name: [score(arrays, base[i][0])
                       for i, (arrays, _) in enumerate(outputs_)] for name, outputs_ in runs.items()}
    summary = {name: {key: over_seeds([s[key] for s in scores]) for key in scores[0]}
               for name, scores in per_seed.items()}
    falls = {name: sum(fell for _, fell in outputs_) for name, outputs_ in {**runs, "base": base}.items()}
    result = {"seeds": list(seeds), "windows_s": WINDOWS, "sway_hz": SWAY_HZ, "matched_fraction": MATCHED_FRACTION,
              "regressors": {name: pairing for name, (pairing, _) in RUN_SETTINGS.items()},
              "references": {name: reference for name, (_, reference) in RUN_SETTINGS.items()},
              "filter_setting": setting, "falls": falls,
              "summary": summary, "per_seed": per_seed, "claims": _claims(summary, setting), "provenance": block}
    provenance.write_json(result, out_dir / "gravity.json")
    _plot({name: outputs_[0][0] for name, outputs_ in runs.items()}, base[0][0], setting, out_dir / "gravity.png")
    return result


def _plot(runs: dict, base: dict, setting: dict, path: pathlib.Path) -> None:
    """Per run: lateral velocities (left) and the MLP filter's ||K|| and psi^T K (right); first seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(runs), 2, figsize=(15, 3.2 * len(runs)), sharex=True,
                                gridspec_kw={"width_ratios": [2.2, 1]}, squeeze=False)
    noise = {"literal": setting["measurement_noise_literal"]}
    for row, (name, arrays) in enumerate(runs.items()):
        t, left, right = arrays["time_s"], axes[row, 0], axes[row, 1]
        left.plot(base["time_s"], base["true_vy"], color="lightgray", lw=0.8, label="true v_y, base controller")
        left.plot(t, arrays["true_vy"], color="tab:orange", lw=0.8, label="true v_y")
        left.plot(t, arrays["v_vy"], color="tab:green", lw=0.6, alpha=0.7, label="state estimate v_y")
        pairing, reference = RUN_SETTINGS[name]
        if pairing == "compensated":
            left.plot(t, arrays["fit_target_vy"], color="tab:olive", lw=0.6, alpha=0.8,
                      label="fit target: v less the tape's pretrained effect")
        left.plot(t, arrays["vss_fitted_vy"], color="tab:blue", lw=1.1, label=f"MLP estimate the update fits ({pairing})")
        if pairing == "executed":
            left.plot(t, arrays["vss_operator_vy"], color="tab:cyan", lw=0.8, label="MLP estimate, operator command")
        left.plot(t, arrays["offset_vy"], color="black", ls="--", lw=0.9, label="du_ss,y (steady-state offset)")
        r2 = noise.get(name, setting["measurement_noise_matched"])
        left.set_title(f"{name}: R1 = 1e-3, R2 = {r2:.3g}, {pairing} pairing, {reference} reference")
        left.set_ylabel("lateral velocity (m/s)")
        right.semilogy(t, np.maximum(arrays["mlp_gain"], 1e-6), color="tab:purple", lw=0.8, label="||K|| MLP")
        right.semilogy(t, np.maximum(arrays["mlp_correction"], 1e-6), color="tab:red", lw=0.8, label="psi^T K MLP")
        right.semilogy(t, np.maximum(arrays["dmdc_correction"], 1e-6), color="tab:gray", lw=0.8, label="psi^T K DMDc")
        right.set_title("filter gain and per-update correction")
        for ax in (left, right):
            for switch in (10.0, 20.0):
                ax.axvline(switch, color="gray", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper left", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    figure.suptitle("Time-varying gravity: MLP finetuning from 10 s, DMDc-MPC and DMDc updates from 20 s (seed "
                    "of the first run)")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    return figure_main(__doc__.splitlines()[0], run, argv)


if __name__ == "__main__":
    sys.exit(main())
