"""Figure 6's claims that can fail: paired in-process / LCM equivalence, a smaller jump, a faster decay.

All three are computed from the per-seed scores that ``tools.paper.figure6`` keeps in
``results/impulse.json`` (``<path>[point][case]["seeds"][seed]``), so they can be recomputed from
the committed JSON; a score the run did not record (the decay time before it was measured) makes
the claim "needs rerun", never a guess.

- Agreement: for every operating point, case and seed, |in process - over LCM| of the post-kick
  error within ``AGREEMENT_MARGIN_FRACTION`` of that point's cut by adaptation (in process, the
  smaller of the two forms' cuts, mean over seeds), a margin fixed before the LCM runs. The earlier
  test (means within 2 standard errors) is kept beside it: seeded kick phases widened the spread
  over seeds about 25x, so it could no longer fail for a 2 % gap.
- Smaller jump: the post-kick peak (mean over seeds and kicks) at least ``MIN_REDUCTION`` lower
  with adaptation, at every point.
- Faster decay: the time from the kick until the smoothed error falls half-way back from its peak
  to the pre-kick level (``impulse_protocol.kick_response``), at least ``MIN_REDUCTION`` shorter.
"""

from __future__ import annotations

import numpy as np

from tools.paper.claims import claim, needs_rerun, previous_definition
from tools.pipeline.impulse_protocol import OPERATING_POINTS, PAPER_FORMS

CASES = ("without", *PAPER_FORMS)
# Ours: the paths must agree to well inside the effect the figure reports, so that taking the LCM path
# cannot change a conclusion; 5 % of the cut is the margin issue 17 proposes, fixed before the rerun.
AGREEMENT_MARGIN_FRACTION = 0.05
AGREEMENT_THRESHOLD = (f"ours: every per-seed difference within {AGREEMENT_MARGIN_FRACTION:.0%} of the point's cut "
                       "(issue 17's margin, fixed before the run; the paper runs no LCM comparison)")
# Ours, for the paper's words "smaller" and "decays faster": a change under 5 % would not be visible in
# the paper's Figure 6 plots, and the three seeds' kick phases move the peak by up to 5 %.
MIN_REDUCTION = 0.05
REDUCTION_THRESHOLD = (f"ours: at least {MIN_REDUCTION:.0%} at every point, for the paper's words (smaller, decays "
                       "faster): a smaller change would not show in its plots")
PAPER_FIGURE6 = "the jump in tracking error after the impulse is smaller, and it decays faster (Figure 6)"
OLD_AGREEMENT_REASON = ("the seeded kick phases widened the spread over seeds about 25x, so a 2-standard-error "
                        "test of the means could no longer fail for the ~2 % per-seed gap (issue 17)")


STANDARD_ERRORS = 2.0  # the earlier test: means agree when closer than this many standard errors of the difference


def standard_error_agreement(tables: dict) -> dict:
    """The earlier agreement test: in-process and LCM means within 2 standard errors, every point and case."""
    worst, worst_case, lines = 0.0, "", []
    for point in OPERATING_POINTS:
        for case in CASES:
            a, b = tables["in_process"][point][case]["post_kick_error"], tables["wire"][point][case]["post_kick_error"]
            if a is None or b is None:
                return claim("figure 6: in process and over LCM agree within seed noise", "(not in the paper)",
                             f"{point} {case} has no usable runs", False)
            noise = np.sqrt(a["std"] ** 2 / a["n"] + b["std"] ** 2 / b["n"])
            ratio = abs(a["mean"] - b["mean"]) / (STANDARD_ERRORS * noise) if noise > 0 else np.inf
            lines.append(f"{point}/{case} {a['mean']:.4f} vs {b['mean']:.4f} ({ratio:.2f})")
            if ratio > worst or not worst_case:
                worst, worst_case = ratio, f"{point}/{case}"
    return claim("figure 6: in process and over LCM agree within seed noise", "(not in the paper)", float(worst),
                 bool(worst <= 1.0),
                 f"largest |in-process - wire| over {STANDARD_ERRORS:g} standard errors of the "
                 f"difference (<= 1 agrees), at {worst_case}; in-process vs wire (ratio): " + "; ".join(lines))


def _seeds(table: dict, point: str, case: str) -> dict:
    """Per-seed scores of one case."""
    return table[point][case]["seeds"]


def _usable(table: dict, point: str, case: str) -> bool:
    """Every seed of the case walked and was scored."""
    rows = _seeds(table, point, case).values()
    return all(not row.get("fell") and row.get("mean_avg") is not None for row in rows)


def point_cut(table: dict, point: str) -> float:
    """The smaller of the two forms' cuts of the mean post-kick error at a point (m/s, means over seeds)."""
    without = np.mean([row["mean_avg"] for row in _seeds(table, point, "without").values()])
    return float(min(without - np.mean([row["mean_avg"] for row in _seeds(table, point, form).values()])
                     for form in PAPER_FORMS))


def agreement_claim(tables: dict, old: dict | None = None) -> dict:
    """Paired equivalence of the in-process and LCM post-kick errors, per seed, within the fixed margin."""
    name = "figure 6: in process and over LCM agree per seed (paired, within 5 % of the cut)"
    previous = previous_definition(old, OLD_AGREEMENT_REASON) if old else None
    local, wire = tables["in_process"], tables["wire"]
    worst, where, lines = 0.0, "", []
    for point in OPERATING_POINTS:
        if not all(_usable(t, point, case) for t in (local, wire) for case in CASES):
            return claim(name, "(not in the paper)", f"{point}: a run fell or did not run", False,
                         threshold=AGREEMENT_THRESHOLD, previous=previous)
        margin = AGREEMENT_MARGIN_FRACTION * point_cut(local, point)
        for case in CASES:
            a, b = _seeds(local, point, case), _seeds(wire, point, case)
            differences = [abs(a[seed]["mean_avg"] - b[seed]["mean_avg"]) for seed in a]
            ratio = max(differences) / margin if margin > 0 else np.inf
            lines.append(f"{point}/{case} {1000 * max(differences):.2f} mm/s ({ratio:.2f})")
            if ratio > worst or not where:
                worst, where = ratio, f"{point}/{case}"
    return claim(name, "(not in the paper)", float(worst), bool(worst <= 1.0),
                 f"largest per-seed |in process - LCM| over the margin (<= 1 agrees), at {where}; margin "
                 f"{AGREEMENT_MARGIN_FRACTION:.0%} of the point's cut; largest difference per case (ratio): "
                 + "; ".join(lines), AGREEMENT_THRESHOLD, previous)


def _reduction_claim(table: dict, path: str, form: str, key: str, what: str, unit_detail: str) -> dict:
    """Per point: 1 - (mean over seeds and kicks of ``key`` with) / (without); holds if all >= MIN_REDUCTION."""
    name = f"figure 6 ({path}, {form} form): {what} with adaptation at all three points"
    reductions = {}
    for point in OPERATING_POINTS:
        if not (_usable(table, point, "without") and _usable(table, point, form)):
            return claim(name, PAPER_FIGURE6, f"{point}: a run fell or did not run", False, threshold=REDUCTION_THRESHOLD)
        rows = {case: list(_seeds(table, point, case).values()) for case in ("without", form)}
        if any(key not in row for case_rows in rows.values() for row in case_rows):
            return needs_rerun(name, PAPER_FIGURE6, f"the run did not record `{key}` per kick "
                               "(python -m tools.paper.experiments impulse)", REDUCTION_THRESHOLD)
        means = {case: float(np.mean([np.mean(row[key]) for row in case_rows])) for case, case_rows in rows.items()}
        reductions[point] = (1.0 - means[form] / means["without"], means)
    smallest = min(value for value, _ in reductions.values())
    detail = "; ".join(f"{point} {means['without']:.3f} -> {means[form]:.3f} {unit_detail} ({100 * value:.1f} %)"
                       for point, (value, means) in reductions.items())
    return claim(name, PAPER_FIGURE6, smallest, bool(smallest >= MIN_REDUCTION),
                 f"smallest reduction over the points, means over seeds and kicks; without -> with: {detail}",
                 REDUCTION_THRESHOLD)


def peak_claim(table: dict, path: str, form: str) -> dict:
    """The jump after a kick (peak error in the 2 s after it) smaller with adaptation."""
    return _reduction_claim(table, path, form, "peak", "peak error after a kick smaller", "m/s")


def decay_claim(table: dict, path: str, form: str) -> dict:
    """The error after a kick decays faster with adaptation (time to half-way back to the pre-kick level)."""
    return _reduction_claim(table, path, form, "time_to_half_s", "post-kick error decays faster (time to half)", "s")


def claims(tables: dict, old_agreement: dict | None = None) -> list[dict]:
    """The peak and decay claims for every path and form, and the paired agreement when both paths ran."""
    records = [make(tables[path], path, form) for make in (peak_claim, decay_claim)
               for path in tables for form in PAPER_FORMS]
    if "wire" in tables:
        records.append(agreement_claim(tables, old_agreement))
    return records
