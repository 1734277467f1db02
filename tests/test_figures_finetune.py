"""Scoring of Figures 2 and 4 and of the finetuning check on small synthetic records."""

import pathlib

import numpy as np
import pytest
import yaml

from tools.paper import figure2, figure4, finetune_check
from tools.paper.claims import check_claims

RATE_HZ = 50.0


def _staircase(overshoot: float, estimate_lag_s: float) -> dict:
    """A 50 Hz record of Figure 2's staircase: v_x overshoots each step by ``overshoot`` and decays."""
    t = np.arange(0.0, figure2.DURATION_S, 1.0 / RATE_HZ)
    command = np.array([figure2.CommandSteps()(time)[0][1] for time in t])
    velocity, estimate = command.copy(), command.copy()
    for k in range(1, len(figure2.STEP_TIMES_S)):
        start, step = figure2.STEP_TIMES_S[k], figure2.FORWARD_MPS[k] - figure2.FORWARD_MPS[k - 1]
        after = t >= start
        since = t[after] - start
        bump = np.where(since < 1.2, np.sin(np.pi * since / 1.2), 0.0)  # past the command for 1.2 s, peak at 0.6 s
        velocity[after] += np.sign(step) * overshoot * bump
        late = after & (t < start + estimate_lag_s)
        estimate[late] = figure2.FORWARD_MPS[k - 1]
    return {"time_s": t, "v_vx": velocity, "vss_vx": estimate, "u_vx": command}


def test_figure2_scores_an_estimate_that_ignores_the_overshoot():
    scores = figure2.step_scores(_staircase(overshoot=0.1, estimate_lag_s=0.05))
    assert len(scores) == len(figure2.STEP_TIMES_S) - 1
    for score in scores:
        assert score["overshoot_mps"] == pytest.approx(0.1, rel=0.05)
        assert score["overshoot_s"] == pytest.approx(1.2, abs=0.1)
        assert score["mlp_deviation_during_overshoot"] < 0.01 < score["velocity_deviation_during_overshoot"]
        assert score["steady_state_error"] < 1e-3
    summary = figure2._seed_summary(scores)
    assert summary["steps_overshooting"] == 4 and summary["mlp_over_velocity_deviation"] < 0.1


def test_figure2_claims_fail_for_an_estimate_that_follows_the_transient():
    arrays = _staircase(overshoot=0.1, estimate_lag_s=0.0)
    arrays["vss_vx"] = arrays["v_vx"].copy()  # an estimate that copies the velocity
    summary = figure2._seed_summary(figure2.step_scores(arrays))
    assert summary["mlp_over_velocity_deviation"] == pytest.approx(1.0)
    claims = check_claims(figure2._claims({key: {"mean": value, "min": value} for key, value in summary.items()}, 4))
    by_name = {record["name"].split(":")[1].strip()[:20]: record["holds"] for record in claims}
    assert by_name["MLP deviation from t"] is False and by_name["MLP tracks the state"] is True


def test_figure4_phasor_and_scores_of_a_known_sway():
    t = np.arange(0.0, figure4.DURATION_S, 1.0 / RATE_HZ)
    sway = np.sin(2 * np.pi * figure4.SWAY_HZ * t)
    zeros = np.zeros_like(t)
    base = {"time_s": t, "true_vy": 0.5 * sway, "v_vy": 0.3 * sway}
    arrays = {"time_s": t, "true_vy": 0.25 * sway, "v_vy": 0.2 * sway, "vss_fitted_vy": 0.16 * np.roll(sway, 5),
              "fit_target_vy": 0.4 * sway, "vss_operator_vy": 0.3 * sway,
              "mlp_gain": zeros + 0.3, "dmdc_gain": zeros, "mlp_correction": zeros + 0.1, "dmdc_correction": zeros}
    assert abs(figure4.sway_phasor(base, "true_vy", 25.0, 40.0)) == pytest.approx(0.5, rel=1e-3)
    score = figure4.score(arrays, base)
    assert score["tracking_vs_fit_target"] == pytest.approx(0.4, rel=1e-2)  # 0.16 of the target's 0.4
    assert score["fitted_estimate_tracking_vs_state_estimate"] == pytest.approx(0.8, rel=1e-2)
    assert score["operator_estimate_over_base_state_estimate_sway"] == pytest.approx(1.0, rel=1e-2)
    assert score["tracking_vs_true"] == pytest.approx(0.64, rel=1e-2)
    assert score["sway_cut"] == pytest.approx(0.5, rel=1e-2)
    assert score["state_estimate_over_true_sway_base"] == pytest.approx(0.6, rel=1e-2)
    assert score["mlp_correction_median_adapting"] == pytest.approx(0.1)


def test_figure4_matched_setting_follows_the_target_share():
    setting = figure4.matched_setting(17.0)
    assert setting["predicted_tracking_matched"] == pytest.approx(figure4.MATCHED_FRACTION)
    assert setting["predicted_tracking_literal"] < 0.15
    assert setting["measurement_noise_matched"] == pytest.approx(2.27, rel=0.01)


def test_finetune_check_speed_error_skips_the_start_up():
    t = np.arange(0.0, 10.0, 1.0 / RATE_HZ)
    arrays = {"time_s": t, "true_vx": np.where(t < 2.0, 0.0, 0.95), "u_vx": np.ones_like(t),
              "du_vx": np.full_like(t, -0.05), "vss_vx": np.full_like(t, 0.9)}
    score = finetune_check.speed_error(arrays)
    assert score["mean_abs"] == pytest.approx(0.05) and score["mean_signed"] == pytest.approx(-0.05)
    assert score["mean_du_vx"] == pytest.approx(-0.05)


def test_shipped_matched_policy_config_carries_the_derived_noise():
    config = yaml.safe_load((pathlib.Path(__file__).parent.parent / "config" / "policies"
                             / "gravity_fig4_matched.yaml").read_text())
    derived = figure4.matched_setting(17.2)["measurement_noise_matched"]  # |psi|^2 measured in results/gravity.json
    assert config["mlp_filter"]["measurement_noise"] == pytest.approx(derived, rel=0.01)


def _gravity_run(estimate_share: float) -> tuple[dict, dict]:
    """A 40 s record: v sways at the gravity frequency; the fitted estimate sways ``estimate_share`` of it, and
    twice its fit target's share after 20 s (a target the MPC shrank), as an over-following estimate would."""
    t = np.arange(0.0, figure4.DURATION_S, 1.0 / RATE_HZ)
    sway, zeros = np.sin(2 * np.pi * figure4.SWAY_HZ * t), np.zeros_like(t)
    arrays = {"time_s": t, "true_vy": 0.3 * sway, "v_vy": 0.2 * sway, "vss_fitted_vy": 0.2 * estimate_share * sway,
              "fit_target_vy": np.where(t < 20.0, 0.2, 0.1 * estimate_share) * sway, "vss_operator_vy": 0.2 * sway,
              "mlp_gain": zeros, "dmdc_gain": zeros, "mlp_correction": zeros, "dmdc_correction": zeros}
    return arrays, {"time_s": t, "true_vy": 0.4 * sway, "v_vy": 0.3 * sway}


@pytest.mark.parametrize("share, holds", [(0.9, True), (2.0, False), (0.1, False)])
def test_figure4_tracking_claim_fails_for_over_following_and_for_ignoring(share, holds):
    from tools.paper import figure4_claims

    values = figure4.score(*_gravity_run(share))
    assert values["tracking_before_mpc_vs_state_estimate"] == pytest.approx(share, rel=1e-2)
    assert values["following_error_before_mpc"] == pytest.approx(abs(share - 1.0), rel=1e-2, abs=1e-3)
    record = figure4_claims.tracking_claim("matched", values)
    assert record["holds"] is holds
    old = record["previous_definition"]  # the fit-target measure: over-following passes it, which is why it changed
    assert old["holds"] is (values["tracking_vs_fit_target"] >= figure4_claims.CLAIM_TRACKING)
    if share == 2.0:
        assert old["holds"] and not record["holds"]
    assert record["threshold"].startswith("ours")
