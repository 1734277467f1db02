"""The experiment runner, the figure claims on small synthetic results, and the report built from JSON."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tools.paper import experiments, figure3, figure6, figure6_claims, figures, report
from tools.pipeline import impulse_protocol
from tools.paper.claims import claim
from tools.paper.figures import Figure, FigureUnavailable
from tools.pipeline.fit_dmdc import KICK_PERIOD_S, SETTLE_S
from tools.paper.impulse_wire import at_adapter_ticks

POINTS = list(impulse_protocol.OPERATING_POINTS)


def synthetic_scores(errors: dict[str, list[float]]) -> dict:
    """Figure 6 scores: the post-kick error of each case per seed, the same at every operating point."""
    return {(point, case, seed): {"fell": False, "mean_avg": value}
            for point in POINTS for case, values in errors.items() for seed, value in enumerate(values)}


def test_figure6_adaptation_claim_holds_only_when_every_point_improves():
    scores = synthetic_scores({"without": [0.10, 0.11, 0.12], "free": [0.07, 0.08, 0.09], "paper": [0.12, 0.13, 0.14]})
    table = figure6.summarise(scores, [0, 1, 2])
    assert table["forward_trot"]["free"]["post_kick_error"]["mean"] == pytest.approx(0.08)
    free = figure6.adaptation_claim(table, "in_process", "free")
    assert free["holds"] and free["ours"] == pytest.approx(1 - 0.08 / 0.11)
    paper = figure6.adaptation_claim(table, "in_process", "paper")
    assert not paper["holds"] and paper["ours"] < 0
    form = figure6.form_claim(table, "in_process")
    assert not form["holds"] and form["ours"] == pytest.approx(0.13 / 0.08)


def test_figure6_a_fallen_seed_makes_the_claim_fail_with_the_reason():
    scores = synthetic_scores({"without": [0.10, 0.11, 0.12], "free": [0.07, 0.08, 0.09], "paper": [0.07, 0.08, 0.09]})
    scores[("turn", "free", 1)]["fell"] = True
    table = figure6.summarise(scores, [0, 1, 2])
    record = figure6.adaptation_claim(table, "wire", "free")
    assert not record["holds"] and "fell" in record["ours"]


def test_figure6_agreement_within_seed_noise_and_not_beyond():
    base = {"without": [0.10, 0.11, 0.12], "free": [0.07, 0.08, 0.09], "paper": [0.075, 0.085, 0.095]}
    near = {case: [v + 0.002 for v in values] for case, values in base.items()}
    far = {case: [v + 0.05 for v in values] for case, values in base.items()}
    local = figure6.summarise(synthetic_scores(base), [0, 1, 2])
    agree = figure6_claims.standard_error_agreement({"in_process": local,
                                                     "wire": figure6.summarise(synthetic_scores(near), [0, 1, 2])})
    assert agree["holds"] and agree["ours"] < 1.0
    differ = figure6_claims.standard_error_agreement({"in_process": local,
                                                      "wire": figure6.summarise(synthetic_scores(far), [0, 1, 2])})
    assert not differ["holds"] and differ["ours"] > 1.0


def synthetic_fit(seed: int, spikes_at_kicks: bool) -> tuple[dict, dict]:
    """Metrics and plot arrays of a fake DMDc fit: small noise residuals, spikes right after kicks or anywhere."""
    rng = np.random.default_rng(seed)
    times = SETTLE_S + np.arange(0.0, 60.0, 0.02)
    residual = rng.normal(0.0, 0.01, (times.size, 3))
    since_kick = np.mod(times - SETTLE_S, KICK_PERIOD_S)
    where = since_kick < 0.05 if spikes_at_kicks else rng.random(times.size) < 0.02
    residual[where] += 0.2
    metrics = {"one_step_rmse": np.sqrt(np.mean(residual**2, axis=0)).tolist(), "error_rms": [0.2, 0.2, 0.2],
               "persistence_rmse": [0.1, 0.1, 0.1]}
    return metrics, {"residual": residual, "residual_time_s": times}


@pytest.mark.parametrize("spikes_at_kicks", [True, False])
def test_figure3_claims_on_a_synthetic_fit(spikes_at_kicks):
    per_seed = [{**m, **figure3.seed_figures(m, p)} for m, p in (synthetic_fit(s, spikes_at_kicks) for s in range(3))]
    summaries = {key: figure3.summary(per_seed, key)
                 for key in ("variance_explained", "rmse_over_persistence", "spike_enrichment_near_kicks")}
    records = {r["name"]: r for r in figure3.claims(summaries)}
    spikes = records["figure 3: the fit's spikes come near the peaks of the perturbations"]
    assert spikes["holds"] is spikes_at_kicks
    tight = records[figure3.TIGHT_FIT]  # no held-out fit in these summaries: a rerun is needed, the old result kept
    assert tight["status"] == "needs rerun" and tight["previous_definition"]["holds"]  # RMSE 0.03, error RMS 0.2
    assert all(row["share_of_samples_near_kicks"] == pytest.approx(0.2 / KICK_PERIOD_S, abs=0.01) for row in per_seed)


def test_wire_scores_use_the_50_hz_instants():
    t = np.arange(0, 100) * 0.002
    kept = at_adapter_ticks({"time_s": t, "true_vy": t * 2})
    np.testing.assert_allclose(kept["time_s"], np.arange(0, 10) * 0.02)
    np.testing.assert_allclose(kept["true_vy"], kept["time_s"] * 2)


def test_resolve_names_why_a_figure_cannot_run():
    with pytest.raises(FigureUnavailable, match="not found"):
        figures.resolve(Figure("x", "Figure X", "t", "tools.no_such_module:run", "c"))
    with pytest.raises(FigureUnavailable, match="takes no `seeds`"):
        figures.resolve(Figure("x", "Figure X", "t", "tools.paper.claims:over_seeds", "c"))
    with pytest.raises(FigureUnavailable, match="made by `make tables`"):
        figures.resolve(figures.BY_NAME["tables"])


def test_runner_writes_each_figure_and_goes_on_past_a_missing_one(tmp_path, monkeypatch):
    def fake_run(seeds, workers=None):
        return {"seeds": list(seeds), "claims": [claim("fake claim", "p", float(len(seeds)), True)]}

    def fake_resolve(figure):
        if figure.name == "figure2":
            raise FigureUnavailable("Figure 2: module tools.paper.figure2 not found")
        return fake_run

    monkeypatch.setattr(figures, "resolve", fake_resolve)
    outcomes = experiments.run_figures(["figure2", "impulse"], [0, 1], results=tmp_path)
    assert outcomes["figure2"].startswith("missing: Figure 2")
    assert outcomes["impulse"] == "ran: 1 of 1 claims hold"
    assert json.loads((tmp_path / "impulse.json").read_text())["seeds"] == [0, 1]
    assert not (tmp_path / "figure2.json").exists()


def write_results(directory):
    """A results folder: Figure 6 with claims and a panel, Figure 4 in the old form, an extra result."""
    (directory / "impulse.json").write_text(json.dumps({"seeds": [0, 1, 2], "panels": ["impulse.png"], "claims": [
        claim("lower with adaptation", "smaller error", 0.2, True, "detail a|b"),
        claim("agree over the wire", "(not in the paper)", 3.1, False)]}))
    (directory / "impulse.png").write_bytes(b"")
    (directory / "gravity.json").write_text(json.dumps({"fell": False}))
    (directory / "friction_sweep.json").write_text(json.dumps({"claims": [claim("never falls", "-", "yes", True)]}))


def test_report_lists_claims_panels_and_what_is_missing(tmp_path):
    write_results(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{report.START}\nPREVIOUS-BLOCK\n{report.END}\nrest\n")
    text = report.run(str(tmp_path), str(readme))
    assert "| Figure 6 | lower with adaptation | smaller error | 0.2 | yes | detail a\\|b |" in text
    assert "| agree over the wire | (not in the paper) | 3.1 | **no** |" in text
    assert "![Figure 6](impulse.png)" in text
    assert "**missing claims**: results/gravity.json" in text
    assert "**missing**: no results/figure2.json" in text
    assert "**missing**: no results/tables.json (`make tables`)" in text
    assert "never falls" in text  # a result outside the registry that has claims is included
    assert (tmp_path / "REPORT.md").read_text().endswith(text)
    updated = readme.read_text()
    assert updated.startswith("intro\n") and updated.endswith(f"{report.END}\nrest\n") and "PREVIOUS-BLOCK" not in updated
    block = updated.split(report.START, 1)[1].split(report.END, 1)[0]
    assert f"[{tmp_path}/REPORT.md]({tmp_path}/REPORT.md)" in block  # README links the full report
    assert "| Figure 6 | impulse rejection at three operating points | 1 of 2 claims hold; seeds [0, 1, 2]; " in block
    assert "**missing**: no results/figure2.json" in block
    assert "lower with adaptation" not in block and "![Figure 6]" not in block  # claims and panels stay in REPORT.md
    assert "Figure 6 has no results yet" in block  # this impulse.json has no per-point tables


def test_report_refuses_a_readme_without_markers_and_a_bad_claim(tmp_path):
    write_results(tmp_path)
    (tmp_path / "README.md").write_text("no markers\n")
    with pytest.raises(SystemExit, match="markers"):
        report.run(str(tmp_path), str(tmp_path / "README.md"))
    (tmp_path / "impulse.json").write_text(json.dumps({"claims": [{"name": "x", "paper": "y", "ours": 1.0}]}))
    with pytest.raises(ValueError, match="lacks"):
        report.run(str(tmp_path), None)


def test_report_command_line(tmp_path):
    write_results(tmp_path)
    done = subprocess.run([sys.executable, "-m", "tools.paper.report", "--results", str(tmp_path), "--readme", ""],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "lower with adaptation" in done.stdout and (tmp_path / "REPORT.md").exists()


def test_figure6_latency_claim_compares_the_forms_with_late_tapes(monkeypatch):
    def fake_wire(cases, policy, mode, cache=None, delay_ms=0.0, realtime_scheduling=False):
        assert delay_ms == figure6.LATENCY_DELAY_MS and {case for _, case, _ in cases} == {"free", "paper"}
        return {"scores": {(p, c, s): {"fell": False, "mean_avg": (0.08 if c == "paper" else 0.10) + 0.001 * s}
                           for p, c, s in cases}}

    monkeypatch.setattr(figure6, "run_over_wire", fake_wire)
    study = figure6.latency_study([0, 1, 2])
    assert study["claim"]["holds"] and study["claim"]["ours"] == pytest.approx(0.081 / 0.101)


def test_kick_windows_hold_the_sample_at_the_kick_on_summed_float_times():
    times = np.cumsum(np.full(1200, 0.02)) - 0.02  # as an in-process run counts time: 9.999999999999876 for 10 s
    assert times[500] < 10.0
    error = np.zeros(times.size)
    error[[int(round(kick / 0.02)) for kick in impulse_protocol.KICK_TIMES_S]] = 1.0  # a spike at each kick instant
    response = impulse_protocol.kick_response({"time_s": times, "true_vx": error, "u_vx": np.zeros(times.size)}, "vx")
    assert response["peak"] == [1.0] * 4 and response["mean"] == pytest.approx([0.01] * 4)


def test_report_names_the_shipped_models_distribution_and_says_when_it_cannot(tmp_path):
    from tools.paper import report
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps({"mlp": {"episodes": 1000, "distribution": "clipped"}}))
    line = report.models_line(manifest)
    assert "1000 episodes" in line and "**clipped**" in line
    manifest.write_text(json.dumps({"mlp": {"episodes": 1000}}))
    assert "**not recorded**" in report.models_line(manifest)
    assert "could not be read" in report.models_line(tmp_path / "missing.json")
    assert "not written by the run" in line
    manifest.write_text(json.dumps({"written_by_run": True, "distribution": "paper", "episodes": 12000, "mlp": {},
                                    "provenance": {"commit": "abcdef0123456"}}))
    assert "12000 episodes" in report.models_line(manifest) and "commit abcdef0123" in report.models_line(manifest)


def test_readme_headline_is_figure6_cut_per_point_from_the_json(tmp_path):
    local = figure6.summarise(synthetic_scores({"without": [0.10, 0.11, 0.12], "free": [0.07, 0.08, 0.09],
                                                "paper": [0.075, 0.085, 0.095]}), [0, 1, 2])
    wire = figure6.summarise(synthetic_scores({"without": [0.10, 0.11, 0.12], "free": [0.05, 0.055, 0.06],
                                               "paper": [0.075, 0.085, 0.095]}), [0, 1, 2])
    points = {point: {"command": [0.0, 1.0, 0.0]} for point in POINTS}
    results = {"impulse": {"seeds": [0, 1, 2], "operating_points": points, "in_process": local, "wire": wire}}
    block = report.render_summary(results, "results/REPORT.md")
    rows = [line for line in block.splitlines() if line.startswith("| forward trot")]
    assert rows == ["| forward trot [0.0, 1.0, 0.0] | 0.1100 | 0.0800 | 27.3 % | 50.0 % |"]  # 1 - 0.08/0.11, 1 - 0.055/0.11
    assert "[results/REPORT.md](results/REPORT.md)" in block and len(block.splitlines()) < 40
    del results["impulse"]["wire"]
    assert "| n/a |" in report.render_summary(results, "results/REPORT.md")
