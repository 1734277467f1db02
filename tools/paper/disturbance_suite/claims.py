"""Per-cell figures of the suite and its four claims (issue 16 (a)-(d)) plus the finetuning check, per split."""

from __future__ import annotations

import numpy as np

from tools.paper.claims import claim
from tools.paper.disturbance_suite.runs import GUARDED

KEEP_CUT = 0.8  # (b) the guarded framework keeps this share of the unguarded cut
MIN_ENGAGED = 0.8  # (b) ... and is engaged this share of the time after start-up
STANDARD_ERRORS = 2.0  # (c) worse than passthrough by more than this many standard errors over seeds
MEDIAN_CUT = 0.25  # (d) median validation cut for mpc
MEASURE = "planar"  # (b)-(d) are judged on the planar error (config/suite.yaml); "axis" is reported beside it
# The second measure (runs.stride_planar_error), added after the first suite run: the planar error of
# the 50 Hz samples holds the trot's own sway, which no adaptation removes (about 0.02 m/s at 1 m/s),
# so cases whose disturbance moves the steady state little cannot reach a 25 % cut on it. The claims
# are computed on both; the verdict stays with MEASURE, fixed before the runs.
SECOND_MEASURE = "stride"
MEASURES = (("error_axis", "axis"), ("error_planar", "planar"), ("error_stride", "stride"))
ADAPTING = ("mpc", "mpc_unguarded", "mpc+finetune", "mpc+finetune_unguarded")


def _paired(runs: list[dict], case: str, policy: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """``key`` of passthrough and ``policy`` on the seeds where both walked."""
    by_seed = {(r["policy"], r["seed"]): r for r in runs if r["case"] == case}
    seeds = sorted({s for p, s in by_seed if p == policy})
    pairs = [(by_seed[("passthrough", s)][key], by_seed[(policy, s)][key]) for s in seeds
             if ("passthrough", s) in by_seed and by_seed[("passthrough", s)][key] is not None
             and by_seed[(policy, s)][key] is not None]
    array = np.array(pairs, dtype=float).reshape(-1, 2)
    return array[:, 0], array[:, 1]


def cells(runs: list[dict]) -> dict:
    """Per case and policy: falls, mean errors, cuts against passthrough, paired excess and its standard error."""
    table = {}
    for case in dict.fromkeys(r["case"] for r in runs):
        for policy in dict.fromkeys(r["policy"] for r in runs if r["case"] == case):
            members = [r for r in runs if r["case"] == case and r["policy"] == policy]
            cell = {"split": members[0]["split"], "family": members[0]["family"], "point": members[0]["point"],
                    "runs": len(members), "falls": sum(r["fell"] for r in members)}
            engaged = [r["engaged_fraction"] for r in members if r["engaged_fraction"] is not None and not r["fell"]]
            cell["engaged_fraction"] = float(np.mean(engaged)) if engaged else None
            for key, label in MEASURES:
                if any(key not in r for r in members):  # a suite JSON written before the measure existed
                    continue
                base, ours = _paired(runs, case, policy, key)
                cell[f"error_{label}"] = float(ours.mean()) if len(ours) else None
                cell[f"cut_{label}"] = float(1.0 - ours.mean() / base.mean()) if len(ours) and base.mean() > 0 else None
                excess = ours - base
                cell[f"excess_{label}"] = float(excess.mean()) if len(excess) else None
                cell[f"excess_{label}_se"] = float(excess.std(ddof=1) / np.sqrt(len(excess))) if len(excess) > 1 else 0.0
            table[f"{case}/{policy}"] = cell
    return table


def split_claims(runs: list[dict], table: dict, split: str, measure: str = MEASURE) -> list[dict]:
    """Claims (a)-(d) and the finetuning check on one split's runs, (b)-(d) judged on ``measure``."""
    runs = [r for r in runs if r["split"] == split]
    if measure != "planar":
        split = f"{split} [{measure} measure]"
    cases = list(dict.fromkeys(r["case"] for r in runs))
    base_fell = {(r["case"], r["seed"]) for r in runs if r["policy"] == "passthrough" and r["fell"]}
    caused = [f"{r['case']}/{r['policy']}/seed {r['seed']}" for r in runs
              if r["policy"] in ADAPTING and r["fell"] and (r["case"], r["seed"]) not in base_fell]
    records = [claim(f"{split}: (a) no fall caused by adaptation", "adaptation falls only where passthrough falls",
                     len(caused), not caused, "falls caused: " + (", ".join(caused) or "none"))]
    misses = []
    for case in cases:
        for policy in GUARDED:
            free, guarded = table[f"{case}/{policy}_unguarded"], table[f"{case}/{policy}"]
            if free["falls"] or free[f"cut_{measure}"] is None or guarded[f"cut_{measure}"] is None:
                continue
            kept = guarded[f"cut_{measure}"] >= min(KEEP_CUT * free[f"cut_{measure}"], free[f"cut_{measure}"])
            engaged = (guarded["engaged_fraction"] or 0.0) >= MIN_ENGAGED
            if not (kept and engaged):
                misses.append(f"{case}/{policy} cut {guarded[f'cut_{measure}']:.2f} vs unguarded {free[f'cut_{measure}']:.2f}, "
                              f"engaged {guarded['engaged_fraction']:.2f}")
    records.append(claim(f"{split}: (b) guard keeps >= 80 % of the cut and is engaged >= 80 % where unguarded walks",
                         "guard does not throw the benefit away", len(misses), not misses,
                         "misses: " + ("; ".join(misses) or "none")))
    worse = [f"{case}/{policy} +{cell[f'excess_{measure}']:.4f} m/s (SE {cell[f'excess_{measure}_se']:.4f})"
             for case in cases for policy in GUARDED for cell in [table[f"{case}/{policy}"]]
             if cell[f"excess_{measure}"] is not None
             and cell[f"excess_{measure}"] > STANDARD_ERRORS * cell[f"excess_{measure}_se"]]
    records.append(claim(f"{split}: (c) mpc and mpc+finetune never worse than passthrough by > 2 SE",
                         "adaptation only ever helps", len(worse), not worse, "worse: " + ("; ".join(worse) or "none")))
    cuts = [table[f"{case}/mpc"][f"cut_{measure}"] for case in cases if table[f"{case}/mpc"][f"cut_{measure}"] is not None]
    median = float(np.median(cuts)) if cuts else float("nan")
    records.append(claim(f"{split}: (d) median {measure} error cut for mpc >= 25 %", "the framework helps",
                         median if cuts else "no cases", bool(cuts) and median >= MEDIAN_CUT,
                         f"over {len(cuts)} cases"))
    records.append(_finetune_claim(runs, table, split, cases))
    return records


def _finetune_claim(runs: list[dict], table: dict, split: str, cases: list[str]) -> dict:
    """mpc+finetune not worse than mpc (by > 2 SE of the paired seeds) under a load at the lateral trot."""
    rows, worse = [], []
    for case in cases:
        cell = table[f"{case}/mpc+finetune"]
        if cell["family"] != "load" or cell["point"] != "lateral":
            continue
        ft = {r["seed"]: r["error_axis"] for r in runs if r["case"] == case and r["policy"] == "mpc+finetune"}
        mpc = {r["seed"]: r["error_axis"] for r in runs if r["case"] == case and r["policy"] == "mpc"}
        diff = np.array([ft[s] - mpc[s] for s in ft if ft[s] is not None and mpc.get(s) is not None])
        if not len(diff):
            continue
        se = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else 0.0
        rows.append(f"{case} {diff.mean():+.4f} m/s (SE {se:.4f})")
        if diff.mean() > STANDARD_ERRORS * se:
            worse.append(case)
    return claim(f"{split}: mpc+finetune not worse than mpc under a lateral-trot load (> 2 SE)",
                 "finetuning does no harm under a steady load", len(worse), bool(rows) and not worse,
                 "; ".join(rows) or "no lateral load case")
