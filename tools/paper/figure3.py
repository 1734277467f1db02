"""Figure 3, the DMDc model's training data and one-step fitting error, over seeds, with its claims.

    python -m tools.paper.figure3 [--seeds 0 1 2]      # or: python -m tools.paper.experiments figure3

Each seed collects the eq. 1 data afresh (``tools.pipeline.fit_dmdc.collect``: 8 base commands x 30 s with
decaying kicks, the shipped MLP) and fits A, B (``tools.pipeline.fit_dmdc.fit``); nothing is written to the
shipped model. The panel shows the first seed's data, with the numbers over every seed written in.
Claims, on the mean over seeds (the paper gives words, not numbers, so the thresholds are ours):

- a tight fit, held out in time: A and B fitted on the first ``FIT_FRACTION`` of every interval
  predict the rest one step ahead with an RMSE at most ``PERSISTENCE_MARGIN`` times that of
  predicting e_{t+1} = e_t, in each component. (The earlier definition, the share of the error
  variance explained in sample, >= ``TIGHT_FIT_VARIANCE``, is kept beside it: persistence itself
  explains 0.86-0.95 of it, so that claim could not fail.)
- spikes near the peaks of the perturbations: the largest residuals (top ``SPIKE_QUANTILE``) fall in
  the ``SPIKE_WINDOW_S`` after a kick at least ``SPIKE_ENRICHMENT`` times as often as samples do.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np
from tqdm import tqdm

from adapter.delay_embedding import embed_segments, snapshot_matrices
from adapter.dmdc import fit_dmdc as fit_dmdc_model
from adapter.dmdc import one_step_residuals
from tools.pipeline import fit_dmdc, provenance
from tools.paper.claims import claim, needs_rerun, over_seeds, previous_definition, write_result

SEEDS = (0, 1, 2)
MLP_PATH = "adapter/models/mlp_h10.npz"
RESULTS = pathlib.Path("results")
FIGURE_PATH = RESULTS / "figure3_dmdc.png"
COMPONENTS = ("wz", "vx", "vy")
TIGHT_FIT_VARIANCE = 0.8  # fraction of the error variance the one-step fit must explain
SPIKE_QUANTILE = 0.99  # residuals above this quantile of |residual| count as spikes
SPIKE_WINDOW_S = 0.2  # "near the peak": within this time after a kick (the kick is the perturbation's peak)
SPIKE_ENRICHMENT = 2.0  # spikes in the window at least this many times the share of samples there
FIT_FRACTION = 2.0 / 3.0  # of each interval's samples after settling: fit on the first part, score on the rest
# Held out, the one-step RMSE must be at most this share of persistence's (e_t+1 = e_t) in every component.
# Ours: the paper gives no number; a fit that is not at least 10 % better than repeating the last error
# has learnt nothing a reader would call a tight fit of the error dynamics.
PERSISTENCE_MARGIN = 0.9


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


def split_in_time(segments: list[dict], fraction: float = FIT_FRACTION) -> tuple[list[dict], list[dict]]:
    """Each interval cut at ``fraction`` of its samples after settling: (first parts, last parts)."""
    first, last = [], []
    for segment in segments:
        settled = np.flatnonzero(segment["time_s"] >= fit_dmdc.SETTLE_S)
        cut = settled[0] + int(round(fraction * settled.size))
        first.append({key: value[:cut] if isinstance(value, np.ndarray) else value for key, value in segment.items()})
        last.append({key: value[cut:] if isinstance(value, np.ndarray) else value for key, value in segment.items()})
    return first, last


def _snapshots(segments: list[dict]):
    """DMDc transitions of the settled samples of ``segments``, none crossing an interval."""
    keep = [s["time_s"] >= fit_dmdc.SETTLE_S for s in segments]
    errors = np.concatenate([s["error"][k] for s, k in zip(segments, keep)])
    delta = np.concatenate([s["delta_u"][k] for s, k in zip(segments, keep)])
    ids = np.concatenate([np.full(k.sum(), s["index"]) for s, k in zip(segments, keep)])
    return snapshot_matrices(*embed_segments(errors, delta, ids, fit_dmdc.N_DELAYS))


def heldout_metrics(segments: list[dict], fraction: float = FIT_FRACTION) -> dict:
    """Fit A, B on the first part of every interval; one-step RMSE, persistence RMSE and error RMS on the rest."""
    fit_part, test_part = split_in_time(segments, fraction)
    model = fit_dmdc_model(_snapshots(fit_part))
    test = _snapshots(test_part)
    next_error = test.next_states[:3].T
    residual = one_step_residuals(model, test)[:, :3]
    persistence = next_error - test.inputs[:3].T
    rmse, persistence_rmse = np.sqrt(np.mean(residual**2, axis=0)), np.sqrt(np.mean(persistence**2, axis=0))
    error_rms = np.sqrt(np.mean(next_error**2, axis=0))
    return {"heldout_fit_fraction": fraction, "heldout_transitions": int(test.num_transitions),
            "heldout_one_step_rmse": rmse.tolist(), "heldout_persistence_rmse": persistence_rmse.tolist(),
            "heldout_error_rms": error_rms.tolist(),
            "heldout_rmse_over_persistence": (rmse / persistence_rmse).tolist(),
            "heldout_variance_explained": (1.0 - (rmse / error_rms) ** 2).tolist()}


def summary(per_seed: list[dict], key: str) -> dict:
    """Over-seeds summary of one per-component figure, by component."""
    return {name: over_seeds([row[key][c] for row in per_seed]) for c, name in enumerate(COMPONENTS)}


def _listed(values: dict, form: str) -> str:
    """'wz 0.1, vx 0.2, vy 0.3'."""
    return ", ".join(f"{name} {form.format(value)}" for name, value in values.items())


def _means(summaries: dict, key: str) -> dict:
    """Mean over seeds of one per-component figure, by component."""
    return {name: summaries[key][name]["mean"] for name in COMPONENTS}


TIGHT_FIT = "figure 3: A and B achieve a tight one-step fit, held out in time (RMSE over persistence's)"
TIGHT_FIT_PAPER = "A and B achieve a tight fit, other than the spikes near the peaks of the perturbations"
TIGHT_FIT_THRESHOLD = (f"ours: at most {PERSISTENCE_MARGIN:g} in every component (the paper gives no number; a fit "
                       "not 10 % better than repeating the last error is no tight fit of the dynamics)")
OLD_DEFINITION_REASON = ("in sample, and predicting e_t+1 = e_t explains 0.86-0.95 of the variance too, so the "
                         "threshold could not fail (issue 17)")


def tight_fit_claim(summaries: dict) -> dict:
    """The held-out tight-fit claim, the in-sample variance-explained claim beside it (or a rerun when absent)."""
    explained = _means(summaries, "variance_explained")
    old = claim("figure 3: A and B achieve a tight one-step fit (variance explained, in sample)",
                "a tight fit (no number given)", min(explained.values()),
                min(explained.values()) >= TIGHT_FIT_VARIANCE,
                f"smallest fraction of the error variance explained, mean over seeds (threshold "
                f"{TIGHT_FIT_VARIANCE:g}); per component: {_listed(explained, '{:.3f}')}")
    previous = previous_definition(old, OLD_DEFINITION_REASON)
    if "heldout_rmse_over_persistence" not in summaries:
        return needs_rerun(TIGHT_FIT, TIGHT_FIT_PAPER, "the run kept no held-out fit (python -m tools.paper."
                           "experiments figure3)", TIGHT_FIT_THRESHOLD, previous)
    ratio = _means(summaries, "heldout_rmse_over_persistence")
    heldout_explained = _means(summaries, "heldout_variance_explained")
    return claim(TIGHT_FIT, TIGHT_FIT_PAPER, max(ratio.values()), max(ratio.values()) <= PERSISTENCE_MARGIN,
                 f"largest one-step RMSE over the persistence RMSE on the last {1 - FIT_FRACTION:.0%} of each "
                 f"interval, A and B fitted on the first {FIT_FRACTION:.0%}, mean over seeds; per component: "
                 f"{_listed(ratio, '{:.3f}')}; held-out variance explained {_listed(heldout_explained, '{:.3f}')}",
                 TIGHT_FIT_THRESHOLD, previous)


def claims(summaries: dict) -> list[dict]:
    """The Figure 3 claims from the over-seeds summaries."""
    persistence = _means(summaries, "rmse_over_persistence")
    enrichment = _means(summaries, "spike_enrichment_near_kicks")
    return [
        tight_fit_claim(summaries),
        claim("figure 3: the fit beats predicting no change (e_t+1 = e_t), in sample", "(implied by a tight fit)",
              max(persistence.values()), max(persistence.values()) < 1.0,
              f"largest one-step RMSE over the persistence RMSE, mean over seeds; per component: "
              f"{_listed(persistence, '{:.3f}')}", "ours: below 1 (any gain over persistence); the held-out "
              "claim above sets the margin"),
        claim("figure 3: the fit's spikes come near the peaks of the perturbations",
              "tight fit other than the spikes near the peaks of the perturbations", min(enrichment.values()),
              min(enrichment.values()) >= SPIKE_ENRICHMENT,
              f"smallest enrichment of the top {100 * (1 - SPIKE_QUANTILE):g} % residuals in the "
              f"{SPIKE_WINDOW_S:g} s after a kick (threshold {SPIKE_ENRICHMENT:g}); per component: "
              f"{_listed(enrichment, '{:.1f}')}", f"ours: {SPIKE_ENRICHMENT:g}x the share of samples in the "
              f"{SPIKE_WINDOW_S:g} s after a kick (the paper's words: spikes near the peaks)"),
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
        segments = fit_dmdc.collect(mlp, seed, interval_s, workers, ray_address)
        _, metrics, plot = fit_dmdc.fit(segments)
        per_seed.append({"seed": seed, **metrics, **seed_figures(metrics, plot), **heldout_metrics(segments)})
        if first_plot is None:
            first_plot, first_metrics = plot, metrics
    keys = ("variance_explained", "rmse_over_persistence", "spike_enrichment_near_kicks", "one_step_rmse",
            "error_rms", "heldout_rmse_over_persistence", "heldout_variance_explained")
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
