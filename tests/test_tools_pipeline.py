"""The offline pipeline's tools, each run briefly: collection (determinism, growth), training, DMDc fit."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from adapter.dmdc import load_dmdc
from adapter.steady_state_mlp import load_mlp
from tools.pipeline import steady_state_episodes
from tools.pipeline.datasets import load_dataset

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tool(*args, timeout=300):
    env = dict(os.environ, PYTHONPATH=ROOT, OMP_NUM_THREADS="1")
    result = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "ss.npz"
    _tool("tools.pipeline.collect_steady_state", "--episodes", "3", "--seed", "5", "--out", str(path), "--quiet")
    return path


def test_collection_records_commands_phases_and_provenance(dataset):
    data = load_dataset(dataset)
    arrays, meta = data.arrays, data.meta
    kept = meta["episodes_kept"]
    assert meta["episodes_attempted"] == 3 and kept + meta["falls"] == 3
    assert arrays["command"].shape == (kept, 1000, 3) and arrays["contact_phase"].shape == (kept, 1000, 4)
    assert meta["seed"] == 5 and meta["transient_s"] == 2.0 and "mujoco" in meta["versions"]
    assert np.allclose(arrays["command"][:, 500], arrays["episode_command"], atol=1e-6)


def test_collection_is_deterministic_and_independent_of_the_worker_count(dataset):
    one_worker = steady_state_episodes.collect(2, seed=5, workers=1, quiet=True)["arrays"]
    reference = load_dataset(dataset).arrays
    assert np.array_equal(one_worker["velocity"].astype(np.float32), reference["velocity"][:2])


def test_collection_grows_an_existing_file(dataset, tmp_path):
    grown = tmp_path / "grown.npz"
    grown.write_bytes(dataset.read_bytes())
    _tool("tools.pipeline.collect_steady_state", "--episodes", "1", "--seed", "5", "--out", str(grown), "--grow", "--quiet")
    meta = load_dataset(grown).meta
    assert meta["episodes_attempted"] == 4
    assert list(load_dataset(grown).arrays["episode_index"])[-1] == 3


def test_training_and_dmdc_fit_write_loadable_models(dataset, tmp_path):
    mlp = tmp_path / "mlp.npz"
    result = _tool("tools.pipeline.train_steady_state", "--data", str(dataset), "--iterations", "300", "--out", str(mlp))
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["parameters"] == 3587 and summary["max_test_episode_mae"] > 0
    network, meta = load_mlp(mlp)
    assert meta["data_seed"] == 5
    dmdc = tmp_path / "dmdc.npz"
    _tool("tools.pipeline.fit_dmdc", "--mlp", str(mlp), "--out", str(dmdc), "--interval", "4", "--plot",
          str(tmp_path / "fig3.png"), "--metrics", str(tmp_path / "fit.json"))
    model = load_dmdc(dmdc)
    assert model.A.shape == (30, 30) and model.gram.shape == (33, 33)
    assert json.loads((tmp_path / "fit.json").read_text())["transitions"] > 100
