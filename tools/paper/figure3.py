"""Figure 3, the DMDc model's training data and one-step fitting error, over seeds, with its claims.

    python -m tools.paper.figure3 [--seeds 0 1 2]      # or: python -m tools.paper.experiments figure3

Each seed collects the eq. 1 data afresh (``tools.pipeline.fit_dmdc.collect``: 8 base commands x 30 s with
decaying kicks, the shipped MLP) and fits A, B (``tools.pipeline.fit_dmdc.fit``); nothing is written to the
shipped model. The panel shows the first seed's data, with the numbers over every seed written in.
Claims, on the mean over seeds (the paper gives words, not numbers, so the thresholds are ours):

- a tight fit: the one-step fit explains at least ``TIGHT_FIT_VARIANCE`` of the error's variance in
  each component, and beats predicting e_{t+1} = e_t;
- spikes near the peaks of the perturbations: the largest residuals (top ``SPIKE_QUANTILE``) fall in
  the ``SPIKE_WINDOW_S`` after a kick at least ``SPIKE_ENRICHMENT`` times as often as samples do.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np
from tqdm import tqdm

from tools.pipeline import fit_dmdc, provenance
from tools.paper.claims import claim, over_seeds, write_result

SEEDS = (0, 1, 2)
MLP_PATH = "adapter/models/mlp_h10.npz"
RESULTS = pathlib.Path("results")
FIGURE_PATH = RESULTS / "figure3_dmdc.png"
COMPONENTS = ("wz", "vx", "vy")
TIGHT_FIT_VARIANCE = 0.8  # fraction of the error variance the one-step fit must explain
SPIKE_QUANTILE = 0.99  # residuals above this quantile of |residual| count as spikes
SPIKE_WINDOW_S = 0.2  # "near the peak": within this time after a kick (the kick is the perturbation's peak)
SPIKE_ENRICHMENT = 2.0  # spikes in the window at least this many times the share of samples there


def seed_figures(metrics: dict, plot: dict) -> dict:
    """Per-seed numbers: variance explained, ratio to persistence and spike enrichment, per component."""
    explained = 1.0 - (np.array(metrics["one_step_rmse"]) / np.array(metrics["error_rms"])) ** 2
    over_persistence = np.array(metrics["one_step_rmse"]) / np.array(metrics["persistence_rmse"])
    near_kick = fit_dmdc.time_since_kick(plot["residual_time_s"]) < SPIKE_WINDOW_S - 1e-9
    enrichment = []
    for c in range(len(COMPONENTS)):
        size = np.abs(plot["residual"][:, c])
        spikes = size > np.quantile(size, SPIKE_QUANTILE)
        enrichment.append(float(near_kick[spikes].mean() / near_kick.mean()))
    return {"variance_explained": explained.tolist(), "rmse_over_persistence": over_persistence.tolist(),
            "spike_enrichment_near_kicks": enrichment, "share_of_samples_near_kicks": float(near_kick.mean())}


def summary(per_seed: list[dict], key: str) -> dict:
    """Over-seeds summary of one per-component figure, by component."""
    return {name: over_seeds([row[key][c] for row in per_seed]) for c, name in enumerate(COMPONENTS)}


def claims(summaries: dict) -> list[dict]:
    """The Figure 3 claims from the over-seeds summaries."""
    explained = {name: summaries["variance_explained"][name]["mean"] for name in COMPONENTS}
    persistence = {name: summaries["rmse_over_persistence"][name]["mean"] for name in COMPONENTS}
    enrichment = {name: summaries["spike_enrichment_near_kicks"][name]["mean"] for name in COMPONENTS}

    def listed(values, form):
        return ", ".join(f"{name} {form.format(value)}" for name, value in values.items())

    return [
        claim("figure 3: A and B achieve a tight one-step fit", "a tight fit (no number given)",
              min(explained.values()), min(explained.values()) >= TIGHT_FIT_VARIANCE,
              f"smallest fraction of the error variance explained, mean over seeds (threshold "
              f"{TIGHT_FIT_VARIANCE:g}); per component: {listed(explained, '{:.3f}')}"),
        claim("figure 3: the fit beats predicting no change (e_t+1 = e_t)", "(implied by a tight fit)",
              max(persistence.values()), max(persistence.values()) < 1.0,
              f"largest one-step RMSE over the persistence RMSE, mean over seeds; per component: "
              f"{listed(persistence, '{:.3f}')}"),
        claim("figure 3: the fit's spikes come near the peaks of the perturbations",
              "tight fit other than the spikes near the peaks of the perturbations", min(enrichment.values()),
              min(enrichment.values()) >= SPIKE_ENRICHMENT,
              f"smallest enrichment of the top {100 * (1 - SPIKE_QUANTILE):g} % residuals in the "
              f"{SPIKE_WINDOW_S:g} s after a kick (threshold {SPIKE_ENRICHMENT:g}); per component: "
              f"{listed(enrichment, '{:.1f}')}"),
    ]


def _panel_numbers(metrics: dict, summaries: dict, seeds: list[int]) -> list[str]:
    """Text per component for the fitting-error panels."""
    texts = []
    for c, name in enumerate(COMPONENTS):
        explained, ratio = summaries["variance_explained"][name], summaries["rmse_over_persistence"][name]
        texts.append(f"seed {seeds[0]}: RMSE {metrics['one_step_rmse'][c]:.4f}, error RMS {metrics['error_rms'][c]:.4f}\n"
                     f"variance explained {explained['mean']:.3f} ± {explained['std']:.3f} ({len(seeds)} seeds)\n"
                     f"RMSE / persistence {ratio['mean']:.3f}; spikes near kicks "
                     f"x{summaries['spike_enrichment_near_kicks'][name]['mean']:.1f}")
    return texts


def run(seeds=SEEDS, workers: int | None = None, ray_address: str | None = None, mlp: str = MLP_PATH,
        interval_s: float = fit_dmdc.INTERVAL_S, figure_path: pathlib.Path = FIGURE_PATH) -> dict:
    """Collect and fit once per seed; the result with claims, and the panel."""
    seeds = list(seeds)
    block = provenance.record(seeds=seeds, models=[mlp, *provenance.default_models()[1:]])  # this MLP, the DMDc default
    per_seed, first_plot, first_metrics = [], None, None
    for seed in tqdm(seeds, desc="figure 3 (DMDc data and fit)", unit="seed", file=sys.stderr):
        _, metrics, plot = fit_dmdc.fit(fit_dmdc.collect(mlp, seed, interval_s, workers, ray_address))
        per_seed.append({"seed": seed, **metrics, **seed_figures(metrics, plot)})
        if first_plot is None:
            first_plot, first_metrics = plot, metrics
    keys = ("variance_explained", "rmse_over_persistence", "spike_enrichment_near_kicks", "one_step_rmse",
            "error_rms")
    summaries = {key: summary(per_seed, key) for key in keys}
    fit_dmdc.plot_figure3(first_plot, str(figure_path), _panel_numbers(first_metrics, summaries, seeds),
                          f"Figure 3: DMDc training data (seed {seeds[0]}; 8 base commands with decaying kicks) "
                          "and one-step fitting error")
    return {"figure": "Figure 3", "seeds": seeds, "mlp": mlp, "interval_s": interval_s,
            "per_seed": [{k: v for k, v in row.items() if k != "multi_step_rmse_by_step"} for row in per_seed],
            "summary": summaries, "claims": claims(summaries), "panels": [figure_path.name],
            "provenance": block}


def main(argv: list[str] | None = None) -> int:
    """Run Figure 3 and write results/figure3.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.workers)
    write_result(result, RESULTS / "figure3.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
