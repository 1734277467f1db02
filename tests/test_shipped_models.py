"""The shipped models: present, loadable, described by their manifest, and useful in closed loop."""

import json
import pathlib

import numpy as np
import yaml

from adapter.dmdc import load_dmdc
from adapter.policy import make_policy
from adapter.steady_state_mlp import load_mlp
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.pipeline import provenance
from tools.pipeline.closed_loop import constant_command, run_closed_loop

MODELS = pathlib.Path(__file__).resolve().parent.parent / "adapter" / "models"
KICK_TIME_S = 2.0
WINDOW_S = 2.0
REQUIRED_REDUCTION = 0.2  # the framework must cut the mean post-kick lateral error by at least 20 %


def test_the_manifest_hashes_are_those_of_the_shipped_files():
    manifest = json.loads((MODELS / "manifest.json").read_text())
    assert set(manifest["files"]) == {path.name for path in MODELS.glob("*.npz")}
    for name, digest in manifest["files"].items():
        assert provenance.sha256_file(MODELS / name) == digest, f"{name} is not the file the manifest describes"


def test_shipped_files_load_and_the_manifest_describes_them():
    manifest = json.loads((MODELS / "manifest.json").read_text())
    network, meta = load_mlp(MODELS / manifest["mlp"]["file"])
    model = load_dmdc(MODELS / manifest["dmdc"]["file"])
    assert network.config.history_steps == 10 and model.A.shape == (30, 30) and model.B.shape == (30, 3)
    assert manifest["episodes"] >= 1000 and "seed" in manifest["dmdc"]
    assert np.max(np.abs(np.linalg.eigvals(model.A))) < 1.0  # a stable error model
    assert (MODELS / "mlp_h10.npz").stat().st_size < 200_000 and (MODELS / "dmdc.npz").stat().st_size < 200_000


def test_the_default_models_are_the_paper_ones_written_by_their_run():
    manifest = json.loads((MODELS / "manifest.json").read_text())
    assert manifest["written_by_run"] and manifest["distribution"] == "paper" and manifest["episodes"] == 12_000
    assert manifest["mlp"]["data"]["episodes_used"] == 12_000 and manifest["heldout"]["episodes"] > 0


def test_the_clipped_alternative_is_what_its_manifest_and_policy_config_name():
    clipped = MODELS / "clipped"
    manifest = json.loads((clipped / "manifest.json").read_text())
    for name, digest in manifest["files"].items():
        assert provenance.sha256_file(clipped / name) == digest, f"clipped/{name} is not the file its manifest describes"
    policy = make_policy("mpc", yaml.safe_load((MODELS.parents[1] / "config/policies/clipped_models.yaml").read_text()))
    assert policy.config.mlp_model.endswith("clipped/mlp_h10.npz")
    assert policy.config.dmdc_model.endswith("clipped/dmdc.npz")


def _post_kick_error(policy_name: str) -> float:
    overrides = {"disturbances": {"impulses": [{"time_s": KICK_TIME_S, "impulse_ns": [0.0, 4.5, 0.0]}]}}
    sim = build_simulation(load_scenario(overrides=overrides), seed=0)
    sim.reset()
    record, fell = run_closed_loop(sim, make_policy(policy_name), constant_command([0.0, 1.0, 0.0]),
                                   KICK_TIME_S + WINDOW_S)
    assert not fell
    arrays = record.arrays()
    window = arrays["time_s"] >= KICK_TIME_S
    return float(np.mean(np.abs(arrays["true_vy"][window])))


def test_mpc_policy_reduces_the_error_after_a_lateral_impulse():
    """Forward trot at 1 m/s, 4.5 N s sideways: DMDc-MPC on the shipped models against the base controller."""
    without = _post_kick_error("passthrough")
    with_framework = _post_kick_error("mpc")
    assert with_framework < (1.0 - REQUIRED_REDUCTION) * without, (without, with_framework)
