"""Friction sweep: the claim is computed from the runs, and the guard keeps mpc up on slippery ground."""

from tools.faults.friction_sweep import DURATION_S, run_one, summarise


def _run(friction, policy, seed, fell, error=0.1, point="forward_trot"):
    return {"friction": friction, "point": point, "policy": policy, "seed": seed, "fell": fell,
            "fall_time_s": 1.0 if fell else None, "post_kick_error": None if fell else error}


def test_claim_fails_only_where_adaptation_falls_and_the_base_walks():
    runs = [_run(0.3, "passthrough", 0, False), _run(0.3, "mpc", 0, True),
            _run(0.25, "passthrough", 0, True), _run(0.25, "mpc", 0, True),
            _run(0.5, "passthrough", 0, False, 0.1), _run(0.5, "mpc", 0, False, 0.07)]
    summary = summarise(runs)
    assert summary["violations"] == ["0.3/forward_trot/mpc/seed 0"]
    assert not summary["adaptation_never_falls_where_base_walks"]
    assert summary["grid"]["0.25/forward_trot/mpc"]["falls"] == 1
    assert abs(summary["mpc_post_kick_error_cut_at_reference"]["forward_trot"] - 0.3) < 1e-9
    assert summary["forward_trot_cut_holds"]


def test_mpc_does_not_fall_at_friction_0_3_where_passthrough_walks():
    """The issue's case: forward trot at 1 m/s with the Figure 6 kicks on friction 0.3, seed 0."""
    assert not run_one((0.3, "forward_trot", "passthrough", 0, DURATION_S))["fell"]
    assert not run_one((0.3, "forward_trot", "mpc", 0, DURATION_S))["fell"]


def test_friction_sweep_runs_as_a_command_line_tool(tmp_path):
    """A tiny grid (one friction, one point, one policy, one 6 s run with one kick) through the executor."""
    import json
    import os
    import subprocess
    import sys

    command = [sys.executable, "-m", "tools.faults.friction_sweep", "--frictions", "0.5", "--points", "lateral_trot",
               "--policies", "passthrough", "--seeds", "1", "--duration", "6", "--workers", "1",
               "--out-dir", str(tmp_path), "--first-seed", "3", "--name", "heldout"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=180, env=os.environ.copy())
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "heldout.json").read_text())
    assert summary["adaptation_never_falls_where_base_walks"]
    assert summary["runs"][0]["post_kick_error"] is not None
    assert summary["runs"][0]["seed"] == 3 and summary["seed_list"] == [3]
    assert summary["provenance"]["seeds"] == [3]
    assert (tmp_path / "heldout.png").stat().st_size > 0


def test_rate_limited_mpc_alone_does_not_fall_after_the_first_kick_at_friction_0_25_on_the_lateral_trot():
    """The case the rate limit fixed, with the robot-side checker off so only the adapter's fix acts:
    without the rate limit the MPC's bang-bang tape tipped the robot over by 5.7 s (seed 0)."""
    from tools.pipeline.closed_loop import constant_command
    from tools.pipeline.experiment_runs import ExperimentRun, run_experiment
    from tools.pipeline.impulse_protocol import impulse_schedule

    overrides = {"disturbances": {"impulses": impulse_schedule("vx")}, "robot": {"ground_friction": 0.25},
                 "safety": {"enabled": False}}
    _, fell = run_experiment(ExperimentRun("mpc", constant_command((0.0, 0.0, 0.33)), 8.0, 0,
                                           scenario_overrides=overrides))
    assert not fell


def test_the_default_rate_limit_keeps_mpc_finetune_up_at_friction_0_3_where_the_earlier_rate_fell():
    """Friction sweep cell 0.3 / forward trot / mpc+finetune / seed 2: with the earlier du rate limit
    (8 rad/s^2, 2 m/s^2) the tape's push after the first kick (5.04 s) added to the base controller's own
    recovery, the feet slid and the robot fell at 5.9 s, where passthrough walks; the default 1 m/s^2 walks."""
    from adapter.framework_config import FrameworkConfig
    from tools.pipeline.closed_loop import constant_command
    from tools.pipeline.experiment_runs import ExperimentRun, run_experiment
    from tools.pipeline.impulse_protocol import impulse_schedule

    overrides = {"disturbances": {"impulses": impulse_schedule("vy", 2)}, "robot": {"ground_friction": 0.3}}

    def fell(policy_config):
        run = ExperimentRun("mpc+finetune", constant_command((0.0, 1.0, 0.0)), 7.0, 2, scenario_overrides=overrides,
                            policy_config=policy_config)
        return run_experiment(run)[1]

    assert FrameworkConfig().mpc.max_offset_rate == (4.0, 1.0, 1.0)
    assert fell({"mpc": {"max_offset_rate": [8.0, 2.0, 2.0]}})
    assert not fell(None)
