"""Disturbance suite: the split file, the folded load, the claims on synthetic runs."""

import dataclasses

import numpy as np
import pytest

from common.typed_config import ConfigError
from robot_sim.robot_config import RobotConfig
from tools.paper.disturbance_suite import floor
from tools.paper.disturbance_suite.cases import Load, SUITE_FILE, folded_trunk, load_suite, scenario_overrides
from tools.paper.disturbance_suite.claims import cells, split_claims
from tools.paper.disturbance_suite.runs import POLICIES, stride_planar_error


def _magnitudes(case) -> tuple:
    """What a case's disturbances are, without its name."""
    return tuple(dataclasses.astuple(getattr(case, key)) if dataclasses.is_dataclass(getattr(case, key))
                 else getattr(case, key) for key in ("load", "push", "kicks", "friction", "tilt"))


def test_validation_uses_its_own_seeds_and_magnitudes():
    suite = load_suite()
    assert not set(suite.tuning.seeds) & set(suite.validation.seeds)
    tuning = {(_magnitudes(case), case.point) for case in suite.tuning.cases}
    assert not [case.name for case in suite.validation.cases if (_magnitudes(case), case.point) in tuning]
    assert {case.family for case in suite.validation.cases} >= {"load", "push", "kicks", "friction", "tilt", "combination"}


def test_an_unknown_key_in_the_suite_file_is_refused(tmp_path):
    bad = tmp_path / "suite.yaml"
    bad.write_text(SUITE_FILE.read_text().replace("startup_s:", "start_up_s:"))
    with pytest.raises(ConfigError, match="start_up_s"):
        load_suite(bad)


def test_a_folded_load_moves_the_com_and_adds_parallel_axis_inertia():
    body = RobotConfig().body
    folded = folded_trunk(Load(1.0, (0.0, 0.33, 0.0)))
    assert folded["mass_kg"] == pytest.approx(body.mass_kg + 1.0)
    com_y = 0.33 / (body.mass_kg + 1.0)
    assert folded["com_m"][1] == pytest.approx(com_y)
    # about x: the trunk's own Ixx, plus both masses' squared distance to the new CoM along y
    expected = body.inertia[0] + body.mass_kg * com_y**2 + 1.0 * (0.33 - com_y) ** 2
    assert folded["inertia"][0] == pytest.approx(expected)
    assert folded["inertia"][2] == pytest.approx(body.inertia[2] + body.mass_kg * com_y**2 + (0.33 - com_y) ** 2)


def test_kicks_are_delayed_by_seed_and_a_push_is_spread_over_its_duration():
    suite = load_suite()
    case = next(c for c in suite.validation.cases if c.kicks is not None and c.push is None and c.load is None)
    times = [[e["time_s"] for e in scenario_overrides(case, seed)["disturbances"]["impulses"]] for seed in (10, 11)]
    assert times[0] != times[1] and all(0 <= a - b < 0.27 for a, b in zip(times[0], case.kicks.times_s))
    push = next(c for c in suite.validation.cases if c.push is not None)
    event = scenario_overrides(push, 10)["disturbances"]["impulses"][0]
    assert event["duration_s"] == push.push.duration_s
    assert np.allclose(event["impulse_ns"][:2], np.array(push.push.force_n) * push.push.duration_s)


def _run(case, policy, seed, error, fell=False, engaged=1.0, family="load", point="lateral"):
    return {"split": "validation", "case": case, "family": family, "point": point, "axis": "vy", "policy": policy,
            "seed": seed, "fell": fell, "fall_time_s": None, "error_axis": None if fell else error,
            "error_planar": None if fell else error, "engaged_fraction": engaged}


def test_the_claims_see_a_fall_caused_by_adaptation_and_a_column_worse_than_passthrough():
    runs = []
    for seed, noise in ((0, 0.0), (1, 0.001), (2, -0.001)):
        runs += [_run("c", "passthrough", seed, 0.1 + noise), _run("c", "mpc_unguarded", seed, 0.05 + noise),
                 _run("c", "mpc", seed, 0.2 + noise, engaged=0.5),  # worse than passthrough, off half the time
                 _run("c", "mpc+finetune_unguarded", seed, 0.05 + noise),
                 _run("c", "mpc+finetune", seed, 0.06 + noise, fell=seed == 2)]
    assert set(r["policy"] for r in runs) == set(POLICIES)
    table = cells(runs)
    claims = {c["name"].split(": ")[1][:3]: c for c in split_claims(runs, table, "validation")}
    assert not claims["(a)"]["holds"] and "c/mpc+finetune/seed 2" in claims["(a)"]["detail"]
    assert not claims["(b)"]["holds"] and "c/mpc cut" in claims["(b)"]["detail"]
    assert not claims["(c)"]["holds"] and "c/mpc +0.1000" in claims["(c)"]["detail"]
    assert not claims["(d)"]["holds"] and claims["(d)"]["ours"] == pytest.approx(-1.0)
    assert table["c/mpc_unguarded"]["cut_planar"] == pytest.approx(0.5)


def test_the_stride_measure_removes_the_gaits_sway_and_keeps_an_offset():
    period_s, rate_hz = 0.26, 50
    t = np.arange(0.0, 10.0, 1.0 / rate_hz)
    sway = 0.05 * np.sin(2 * np.pi * t / period_s)  # one trot cycle: 13 samples at 50 Hz
    assert stride_planar_error(sway, np.zeros_like(t), period_s) < 0.002  # the sample measure sees ~0.032
    assert stride_planar_error(sway + 0.02, np.zeros_like(t), period_s) == pytest.approx(0.02, abs=0.002)
    assert stride_planar_error(np.zeros(5), np.zeros(5), period_s) is None  # shorter than one cycle


def test_the_claims_on_the_second_measure_are_labelled_and_judged_on_it():
    runs = []
    for seed in (0, 1, 2):
        for policy in POLICIES:
            run = _run("c", policy, seed, 0.1 + 0.001 * seed)
            run["error_stride"] = (0.04 if policy == "passthrough" else 0.01) + 0.001 * seed  # a 75 % cut
            runs.append(run)
    table = cells(runs)
    planar = {c["name"].split(": ")[1][:3]: c for c in split_claims(runs, table, "validation")}
    stride = {c["name"].split(": ")[1][:3]: c for c in split_claims(runs, table, "validation", "stride")}
    assert not planar["(d)"]["holds"] and planar["(d)"]["ours"] == pytest.approx(0.0)
    assert stride["(d)"]["holds"] and stride["(d)"]["ours"] == pytest.approx(0.74, abs=0.02)
    assert all("[stride measure]" in c["name"] for c in stride.values())
    old = [{k: v for k, v in r.items() if k != "error_stride"} for r in runs]  # a JSON from before the measure
    assert "cut_stride" not in cells(old)["c/mpc"]


def test_the_floor_predicts_harm_where_the_mlps_own_error_outweighs_the_disturbance():
    def row(case, point, seed, e, tracking):
        return {"case": case, "point": point, "seed": seed, "fell": False, "e": e, "tracking": tracking,
                "estimator": [0.0, 0.0]}

    # the MLP reads 0.01 m/s fast at this point; a small load slows the robot by 0.002, a large one by 0.03
    runs = [row(floor.UNDISTURBED, "forward_slow", 0, [0.010, 0.0], [0.006, 0.0]),
            row("small", "forward_slow", 0, [0.012, 0.0], [0.004, 0.0]),
            row("large", "forward_slow", 0, [0.040, 0.0], [-0.024, 0.0])]
    small, large = floor.case_floor(runs, "small", "forward_slow"), floor.case_floor(runs, "large", "forward_slow")
    assert small["mlp_bias_planar"] == pytest.approx(0.010) and small["disturbance_part_planar"] == pytest.approx(0.002)
    assert small["predicted_worse"] and small["steady_offset_if_e_cancelled"] == pytest.approx(0.016)
    assert not large["predicted_worse"] and large["steady_offset_if_e_cancelled"] == pytest.approx(0.016)
    suite = {"cells": {"small/mpc": {"excess_planar": 0.004, "excess_planar_se": 0.0001},
                       "large/mpc": {"excess_planar": -0.01, "excess_planar_se": 0.0001}}}
    assert floor.measured_worse(suite, "small") and not floor.measured_worse(suite, "large")
    assert floor.measured_worse(suite, "never_run") is None
    fallen = [{**runs[0], "case": "slippery", "fell": True}]
    assert floor.case_floor(runs + fallen, "slippery", "forward_slow")["predicted_worse"] is None
