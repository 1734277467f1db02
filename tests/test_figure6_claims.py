"""Figure 6's claims that can fail: a smaller jump, a faster decay, and per-seed agreement of the two paths."""

from __future__ import annotations

import numpy as np
import pytest

from tools.paper import figure6, figure6_claims
from tools.pipeline import impulse_protocol

POINTS = list(impulse_protocol.OPERATING_POINTS)
SEEDS = [0, 1, 2]


def scores(errors: dict[str, list[float]], peaks: dict[str, float], halves: dict[str, float] | None = None) -> dict:
    """Per-seed scores of every case at every point: post-kick error per seed, peak and time to half per kick."""
    table = {}
    for point in POINTS:
        for case, values in errors.items():
            for seed, value in enumerate(values):
                row = {"fell": False, "mean_avg": value, "peak": [peaks[case]] * 4}
                if halves is not None:
                    row["time_to_half_s"] = [halves[case]] * 4
                table[(point, case, seed)] = row
    return figure6.summarise(table, SEEDS)


ERRORS = {"without": [0.10, 0.11, 0.12], "free": [0.07, 0.08, 0.09], "paper": [0.075, 0.085, 0.095]}


def test_a_run_without_adaptation_as_the_with_case_makes_the_peak_claim_fail():
    unchanged = scores({case: ERRORS["without"] for case in ERRORS}, {case: 0.55 for case in ERRORS})
    record = figure6_claims.peak_claim(unchanged, "in_process", "free")
    assert not record["holds"] and record["ours"] == pytest.approx(0.0)
    lower = scores(ERRORS, {"without": 0.55, "free": 0.40, "paper": 0.45})
    assert figure6_claims.peak_claim(lower, "in_process", "free")["holds"]
    assert not figure6_claims.peak_claim(scores(ERRORS, {"without": 0.55, "free": 0.54, "paper": 0.54}),
                                         "in_process", "free")["holds"]  # 2 % smaller: under the 5 % mark


def test_decay_claim_follows_the_time_to_half_and_needs_a_rerun_without_it():
    faster = scores(ERRORS, {c: 0.5 for c in ERRORS}, {"without": 0.6, "free": 0.3, "paper": 0.62})
    assert figure6_claims.decay_claim(faster, "wire", "free")["holds"]
    assert not figure6_claims.decay_claim(faster, "wire", "paper")["holds"]
    old_run = scores(ERRORS, {c: 0.5 for c in ERRORS})
    record = figure6_claims.decay_claim(old_run, "wire", "free")
    assert record["status"] == "needs rerun" and not record["holds"]


def test_time_to_half_of_a_known_exponential_decay():
    t = np.arange(0.0, impulse_protocol.RESPONSE_WINDOW_S, 0.02)
    tau = 0.4
    error = 0.05 + 0.5 * np.exp(-t / tau)
    half = impulse_protocol.time_to_half(t, error, 0.05)
    assert half == pytest.approx(tau * np.log(2), abs=0.1)  # the smoothing over one trot cycle shifts it a little
    never = impulse_protocol.time_to_half(t, np.full(t.size, 0.5), 0.05)  # no decay: the whole window, not less
    assert never == impulse_protocol.RESPONSE_WINDOW_S


def test_paired_agreement_fails_for_a_per_seed_gap_the_standard_error_test_lets_through():
    spread = {case: [v - 0.03, v, v + 0.03] for case, v in (("without", 0.11), ("free", 0.08), ("paper", 0.085))}
    local = scores(spread, {c: 0.5 for c in spread})
    gap = scores({case: [v * 1.02 for v in values] for case, values in spread.items()}, {c: 0.5 for c in spread})
    tables = {"in_process": local, "wire": gap}
    old = figure6_claims.standard_error_agreement(tables)
    record = figure6_claims.agreement_claim(tables, old)
    assert old["holds"] and not record["holds"]  # 2 % apart: within 2 standard errors, but over 5 % of the cut
    assert record["previous_definition"]["holds"] and "25x" in record["previous_definition"]["reason_changed"]
    close = scores({case: [v + 0.0001 for v in values] for case, values in spread.items()}, {c: 0.5 for c in spread})
    assert figure6_claims.agreement_claim({"in_process": local, "wire": close})["holds"]


def test_claims_recomputed_from_a_committed_json_keep_every_claim_computed():
    result = {"in_process": scores(ERRORS, {c: 0.5 for c in ERRORS}), "wire": scores(ERRORS, {c: 0.5 for c in ERRORS}),
              "latency_study": None}
    names = [record["name"] for record in figure6.recompute_claims(result)]
    assert len(names) == len(set(names)) and any("agree per seed" in name for name in names)
    assert sum("decays faster" in name for name in names) == 4 and sum("peak error" in name for name in names) == 4
