"""Figure 3's tight-fit claim held out in time: it fails where predicting e_t+1 = e_t does as well as the fit."""

from __future__ import annotations

import numpy as np
import pytest

from tools.paper import figure3
from tools.pipeline import fit_dmdc

INTERVAL_S = 30.0
STEP_S = 0.02


def synthetic_segments(kind: str, seed: int = 0) -> list[dict]:
    """Eight intervals of 50 Hz errors: a random walk nothing drives ("persistence"), or kicked decaying dynamics."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, INTERVAL_S, STEP_S)
    segments = []
    for index in range(len(fit_dmdc.BASE_COMMANDS)):
        delta = np.zeros((t.size, 3))
        kicks = np.flatnonzero(np.isclose(np.mod(t - fit_dmdc.SETTLE_S, fit_dmdc.KICK_PERIOD_S), 0.0, atol=1e-9))
        for start in kicks:
            delta[start:] = 0.0
            delta[start:] += rng.uniform(-0.3, 0.3, 3) * 0.9 ** np.arange(t.size - start)[:, None]
        error = np.zeros((t.size, 3))
        for k in range(1, t.size):
            if kind == "persistence":  # the best one-step prediction is the last error itself
                error[k] = error[k - 1] + rng.normal(0.0, 0.01, 3)
            else:  # e_t+1 = 0.8 e_t + 0.5 du_t + noise: the offsets drive it, a fit beats persistence
                error[k] = 0.8 * error[k - 1] + 0.5 * delta[k - 1] + rng.normal(0.0, 0.002, 3)
        segments.append({"index": index, "fell": False, "time_s": t, "error": error, "delta_u": delta})
    return segments


def _claims(kind: str) -> dict:
    per_seed = []
    for seed in range(3):
        segments = synthetic_segments(kind, seed)
        _, metrics, plot = fit_dmdc.fit(segments)
        per_seed.append({**metrics, **figure3.seed_figures(metrics, plot), **figure3.heldout_metrics(segments)})
    keys = ("variance_explained", "rmse_over_persistence", "spike_enrichment_near_kicks",
            "heldout_rmse_over_persistence", "heldout_variance_explained")
    return {r["name"]: r for r in figure3.claims({key: figure3.summary(per_seed, key) for key in keys})}


def test_the_split_is_in_time_within_every_interval():
    first, last = figure3.split_in_time(synthetic_segments("dynamics"))
    for head, tail in zip(first, last):
        assert head["time_s"][-1] < tail["time_s"][0] and head["index"] == tail["index"]
        settled = (head["time_s"] >= fit_dmdc.SETTLE_S).sum()
        assert settled == pytest.approx(figure3.FIT_FRACTION * (settled + tail["time_s"].size), abs=1)


def test_persistence_data_make_the_tight_fit_claim_fail_though_the_old_definition_holds():
    record = _claims("persistence")[figure3.TIGHT_FIT]
    assert not record["holds"] and record["ours"] > figure3.PERSISTENCE_MARGIN
    assert record["previous_definition"]["holds"]  # variance explained in sample: the claim that could not fail
    assert record["threshold"].startswith("ours")


def test_dynamics_driven_by_the_offsets_make_it_hold():
    record = _claims("dynamics")[figure3.TIGHT_FIT]
    assert record["holds"] and record["ours"] < 0.5


def test_without_a_held_out_fit_the_claim_needs_a_rerun():
    per_seed = [{"variance_explained": [0.9] * 3, "rmse_over_persistence": [0.8] * 3,
                 "spike_enrichment_near_kicks": [5.0] * 3}]
    summaries = {key: figure3.summary(per_seed, key) for key in per_seed[0]}
    record = {r["name"]: r for r in figure3.claims(summaries)}[figure3.TIGHT_FIT]
    assert record["status"] == "needs rerun" and not record["holds"] and record["previous_definition"]["holds"]
