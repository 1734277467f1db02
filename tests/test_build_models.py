"""`make models` end to end at a tiny size: collection, MLP, DMDc fit, and the manifest written by the run."""

from __future__ import annotations

import json

from adapter.dmdc import load_dmdc
from adapter.steady_state_mlp import load_mlp
from tools.pipeline import build_models, provenance
from tools.pipeline.datasets import load_dataset, shard_directory

EPISODES, TEST_EPISODES = 5, 2
ITERATIONS = 60
DMDC_INTERVAL_S = 4.0


def test_tiny_build_writes_models_and_a_manifest_from_the_run(tmp_path):
    data, test = tmp_path / "data" / "train.npz", tmp_path / "data" / "test.npz"
    models = tmp_path / "models"
    manifest = build_models.run("paper", EPISODES, 0, TEST_EPISODES, ITERATIONS, str(data), str(test), models,
                                DMDC_INTERVAL_S, dmdc_metrics=None, workers=1)
    assert json.loads((models / "manifest.json").read_text()) == json.loads(json.dumps(manifest))
    assert manifest["written_by_run"] and manifest["distribution"] == "paper" and manifest["episodes"] == EPISODES
    for name, digest in manifest["files"].items():  # the hashes are of the files the run wrote
        assert provenance.sha256_file(models / name) == digest
    assert set(manifest["files"]) == {"mlp_h10.npz", "dmdc.npz"}
    meta = load_dataset(data).meta
    assert meta["distribution"] == "paper" and meta["episodes_attempted"] == EPISODES
    assert manifest["mlp"]["data"]["falls"] == meta["falls"] and manifest["seeds"]["test_data"] == 1
    assert any(shard_directory(data).glob("episodes_*.npz"))  # collected in resumable shards
    heldout = manifest["heldout"]
    assert 0 < heldout["median"] <= heldout["p95"] <= heldout["max"]
    assert manifest["provenance"]["commit"] == provenance.git_state()["commit"]
    network, meta = load_mlp(models / "mlp_h10.npz")
    assert network.config.history_steps == 10 and meta["data"] == str(data)
    assert load_dmdc(models / "dmdc.npz").A.shape == (30, 30)
    again = build_models.ensure_data(str(data), EPISODES, 0, "paper")  # enough on disk: nothing collected
    assert again["created_utc"] == load_dataset(data).meta["created_utc"]
