"""Figure 4's claims from the over-seeds summaries of ``tools.paper.figure4`` (also from a committed gravity.json).

Tracking is scored on one measure for every run (15-20 s, the MPC off, where v is what every pairing
fits), two-sided so that over-following fails; the earlier measure (the estimate over its own fit
target, 25-40 s) stays as a second labelled figure and as the claim's previous definition.
"""

from __future__ import annotations

from tools.paper.claims import claim, previous_definition

CLAIM_TRACKING, CLAIM_SWAY_CUT = 0.7, 0.4  # issue 9: the matched run follows >= 70 %, cuts the sway >= 40 %
TRACKING_BAND = (CLAIM_TRACKING, 1.0 / CLAIM_TRACKING)  # follows: 70 % of the sway at least, 1/0.7 at most
# run name -> (MLP update pairing, MPC reference); "literal" and "matched" use the defaults
RUN_SETTINGS = {"literal": ("compensated", "nominal"), "matched": ("compensated", "nominal"),
                "matched_paper_pairing": ("operator", "nominal"),
                "matched_executed_learned": ("executed", "learned")}  # the previous default, kept as the oracle

PAPER_TRACKING = "as the filter converges, the MLP adjusts its estimate to capture the oscillatory behaviour"
TRACKING_THRESHOLD = (f"ours (issue 9's {CLAIM_TRACKING:.0%}, made two-sided): the estimate's sway "
                      f"{TRACKING_BAND[0]:.2f}-{TRACKING_BAND[1]:.2f} of v's, so over-following fails too")
FIT_TARGET_REASON = ("the fit target (v less the tape's pretrained effect, MPC on) is what the matched R2 was derived "
                     "to follow at 90 %, so the claim checked the filter against its own design and passed "
                     "over-following (issue 17); kept as a second, labelled figure")


def _mlp_noise(run_name: str, setting: dict | None) -> str:
    """R2 of a run as text."""
    if setting is None:
        return ""
    noise = setting["measurement_noise_literal" if run_name == "literal" else "measurement_noise_matched"]
    return f"R2 = {noise:.3g}; "


def tracking_claim(run_name: str, values: dict, setting: dict | None = None) -> dict:
    """The estimate follows v's sway with the MPC off (15-20 s), one measure for every run; the fit-target one beside."""
    pairing, reference = RUN_SETTINGS[run_name]
    old = claim(f"figure 4 ({run_name}): estimate follows the sway of its fit target after 20 s (share of amplitude)",
                PAPER_TRACKING, values["tracking_vs_fit_target"], values["tracking_vs_fit_target"] >= CLAIM_TRACKING,
                f"{pairing} pairing, {reference} reference; sway of the estimate the MLP update fits over its fit "
                "target's, 25-40 s")
    # 15-20 s: the tape is zero, so every pairing's fit target is v; committed runs kept it under the fit-target name
    ratio = values.get("tracking_before_mpc_vs_state_estimate", values["tracking_before_mpc_vs_fit_target"])
    extra = "".join(f"; {label} {values[key]:.2f}" for key, label in (
        ("following_error_before_mpc", "complex following error |P_est - P_v| / |P_v|"),
        ("tracking_before_mpc_vs_true", "over the true v_y's sway (ground truth)")) if key in values)
    return claim(f"figure 4 ({run_name}): estimate follows the sway of v_y with the MPC off (15-20 s, share of "
                 "amplitude)", PAPER_TRACKING, ratio, TRACKING_BAND[0] <= ratio <= TRACKING_BAND[1],
                 f"{_mlp_noise(run_name, setting)}{pairing} pairing; sway amplitude of the estimate the MLP update "
                 f"fits over the state estimate's, 15-20 s (finetuning on, MPC off: v is every pairing's target)"
                 f"{extra}", TRACKING_THRESHOLD, previous_definition(old, FIT_TARGET_REASON))


def fit_target_claim(run_name: str, values: dict) -> dict:
    """The earlier tracking measure, kept as a second labelled figure: the estimate over its fit target, 25-40 s."""
    pairing, reference = RUN_SETTINGS[run_name]
    tracking = values["tracking_vs_fit_target"]
    return claim(f"figure 4 ({run_name}), fit-target measure: estimate's sway over its fit target's, 25-40 s",
                 PAPER_TRACKING, tracking, tracking >= CLAIM_TRACKING,
                 f"{pairing} pairing, {reference} reference; the operator command's estimate over v: "
                 f"{values['operator_estimate_tracking_vs_state_estimate']:.2f}, over the base controller's sway: "
                 f"{values['operator_estimate_over_base_state_estimate_sway']:.2f}; not the claim's measure: "
                 "the matched R2 was derived to follow this target",
                 f"ours: issue 9's {CLAIM_TRACKING:.0%}, one-sided")


def _claims(summary: dict, setting: dict | None = None) -> list[dict]:
    """Per run (mean over seeds): tracking on the common measure, the fit-target figure, the sway cut."""
    claims = []
    for run_name in ("matched", "matched_paper_pairing", "matched_executed_learned", "literal"):
        values = {key: summary[run_name][key]["mean"] for key in summary[run_name]}
        cut = values["sway_cut"]
        pairing, reference = RUN_SETTINGS[run_name]
        claims.append(tracking_claim(run_name, values, setting))
        claims.append(fit_target_claim(run_name, values))
        claims.append(claim(f"figure 4 ({run_name}): lateral sway RMS cut against the base controller",
                            "the DMDc-MPC reduces the amplitude of the oscillations",
                            cut, cut >= CLAIM_SWAY_CUT, f"1 - RMS(true v_y) / base controller's, 25-40 s; "
                                                        f"{pairing} pairing, {reference} reference",
                            f"ours: issue 9's {CLAIM_SWAY_CUT:.0%} (the paper's words: reduces)"))
    return claims


def recompute_claims(result: dict) -> list[dict]:
    """The claims of a results/gravity.json, recomputed from the summaries it holds."""
    return _claims(result["summary"], result.get("filter_setting"))
