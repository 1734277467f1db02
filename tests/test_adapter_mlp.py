"""Steady-state MLP: layout, parameter count, numpy path, finetuning form, training, files."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from adapter.artifact_io import ArtifactFileError, write_artifact
from adapter.mlp_finetune import FinetuneConfig, FinetunedSteadyStateEstimator
from adapter.steady_state_mlp import (
    MLP_FILE_KIND,
    MLP_FORMAT_VERSION,
    MlpConfig,
    MlpNumpy,
    SteadyStateMlp,
    count_parameters,
    flatten_observation,
    load_mlp,
    save_mlp,
)
from adapter.train_mlp import TrainConfig, episode_mae_report, predict, split_episodes, train_steady_state_mlp

DESCRIBED_PARAMETER_COUNT = 3587  # 77*16+16 + 16*64+64 + 2*64 + 64*16+16 + 2*16 + 16*3+3
PAPER_PARAMETER_COUNTS = {1: 6627, 10: 7635, 20: 8755}  # paper Table 2, by H


def random_model(seed: int = 0, config: MlpConfig = MlpConfig()) -> SteadyStateMlp:
    """An untrained model with non-trivial standardisation and LayerNorm parameters."""
    torch.manual_seed(seed)
    model = SteadyStateMlp(config)
    rng = np.random.default_rng(seed)
    model.set_normalisation(rng.normal(0.5, 2.0, (200, config.input_dim)), rng.normal(1.0, 0.3, (200, 3)))
    with torch.no_grad():
        for module in model.hidden:
            if isinstance(module, nn.LayerNorm):
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.5, 0.5)
    return model.eval()


def test_shapes_and_layer_order():
    model = random_model()
    kinds = [type(module).__name__ for module in model.hidden]
    assert kinds == ["Linear", "ReLU", "Linear", "ReLU", "LayerNorm", "Linear", "LayerNorm"]
    observation = flatten_observation(np.zeros((11, 3)), np.zeros((11, 4)))
    assert observation.shape == (77,) == (model.config.input_dim,)
    batch = torch.zeros((5, 77))
    assert model(batch).shape == (5, 3)
    assert model.embedding(batch).shape == (5, 16)


def test_parameter_count_against_the_paper():
    model = random_model()
    print(f"described architecture: {model.num_parameters()} parameters; paper Table 2 says 7635 for H = 10")
    assert model.num_parameters() == count_parameters(MlpConfig()) == DESCRIBED_PARAMETER_COUNT
    for history, paper_count in PAPER_PARAMETER_COUNTS.items():  # H samples and a second 64-wide layer
        variant = MlpConfig(history_steps=history - 1, hidden_sizes=(16, 64, 64, 16))
        assert count_parameters(variant) == SteadyStateMlp(variant).num_parameters() == paper_count


def test_numpy_path_matches_torch():
    model = random_model(seed=3)
    fast = MlpNumpy(model)
    observations = np.random.default_rng(4).normal(0.5, 2.0, (20, 77))
    with torch.no_grad():
        expected = model(torch.as_tensor(observations, dtype=torch.float32)).numpy()
        expected_embedding = model.embedding(torch.as_tensor(observations, dtype=torch.float32)).numpy()
    got = np.array([fast.predict(observation) for observation in observations])
    assert np.max(np.abs(got - expected)) < 1e-5
    assert np.max(np.abs(np.array([fast.embedding(o) for o in observations]) - expected_embedding)) < 1e-5
    weights, bias = fast.last_layer_weights()
    assert np.allclose(fast.embedding(observations[0]) @ weights + bias, got[0])


def test_correction_finetuning_starts_at_the_pretrained_output_and_learns_an_offset():
    fast = MlpNumpy(random_model(seed=5))
    rng = np.random.default_rng(6)
    quick = FinetuneConfig(form="correction", process_noise=0.0, measurement_noise=1e-2)
    estimator = FinetunedSteadyStateEstimator(fast, quick)
    observation = rng.normal(0.5, 2.0, 77)
    first = estimator.estimate(observation)
    assert np.array_equal(first.velocity, fast.predict(observation))
    assert estimator.num_features == 17
    offset = np.array([0.1, -0.2, 0.05])
    for _ in range(300):
        estimate = estimator.estimate(rng.normal(0.5, 2.0, 77))
        estimator.update(estimate, estimate.pretrained_velocity + offset)
    check = estimator.estimate(observation)
    assert np.allclose(check.velocity - check.pretrained_velocity, offset, atol=1e-3)
    assert estimator.filter.last_gain_norm > 0.0


def test_replace_finetuning_starts_at_zero():
    fast = MlpNumpy(random_model(seed=7))
    estimator = FinetunedSteadyStateEstimator(fast, FinetuneConfig(form="replace", use_bias_feature=False))
    estimate = estimator.estimate(np.ones(77))
    assert estimator.num_features == 16
    assert not estimate.velocity.any() and estimate.pretrained_velocity.any()


def synthetic_dataset(num_episodes: int = 24, samples: int = 60, seed: int = 0):
    """A smooth target of the command history plus a gait-like oscillation, one command per episode."""
    rng = np.random.default_rng(seed)
    observations, targets, ids = [], [], []
    for episode in range(num_episodes):
        command = rng.normal([0.0, 0.5, 0.0], [0.5, 0.7, 0.5])
        for sample in range(samples):
            phases = (sample * 0.1 + np.arange(11)[:, None] * 0.01 + np.array([0.0, 0.5, 0.5, 0.0])) % 1.0
            observations.append(flatten_observation(np.tile(command, (11, 1)), phases))
            wobble = 0.05 * np.sin(2 * np.pi * phases[-1, 0])
            targets.append([0.9 * command[0], np.tanh(command[1]) + wobble, 0.8 * command[2] - wobble])
            ids.append(episode)
    return np.array(observations), np.array(targets), np.array(ids)


def test_training_reduces_test_mae_and_is_deterministic():
    observations, targets, ids = synthetic_dataset()
    config = TrainConfig(iterations=1500, evaluation_interval=100, seed=1)
    result = train_steady_state_mlp(observations, targets, ids, MlpConfig(), config)
    test_rows = np.isin(ids, result.split.test)
    untrained = episode_mae_report(random_model(seed=1), observations[test_rows], targets[test_rows], ids[test_rows])
    trained_mae, untrained_mae = result.test_report.max_episode_mae, untrained.max_episode_mae
    print(f"max test episode MAE: trained {trained_mae:.4f}, untrained {untrained_mae:.4f}")
    assert result.test_report.max_episode_mae < 0.25 * untrained.max_episode_mae
    assert result.test_report.max_episode_mae_per_component.shape == (3,)
    again = train_steady_state_mlp(observations, targets, ids, MlpConfig(), TrainConfig(iterations=50, seed=1))
    twice = train_steady_state_mlp(observations, targets, ids, MlpConfig(), TrainConfig(iterations=50, seed=1))
    assert np.array_equal(predict(again.model, observations[:10]), predict(twice.model, observations[:10]))


def test_episode_split_and_max_episode_mae_metric():
    split = split_episodes(np.repeat(np.arange(20), 3), 0.15, 0.15, np.random.default_rng(0))
    parts = [set(split.train), set(split.validation), set(split.test)]
    assert set.union(*parts) == set(range(20)) and sum(map(len, parts)) == 20
    model = random_model(seed=8)
    observations = np.random.default_rng(9).normal(size=(6, 77))
    predictions = predict(model, observations)
    targets = predictions + np.array([[0.1, 0, 0], [0.1, 0, 0], [0, 0.6, 0], [0, 0, 0], [0, 0, 0.3], [0, 0, 0.3]])
    report = episode_mae_report(model, observations, targets, np.array([0, 0, 1, 1, 2, 2]))
    assert np.isclose(report.max_episode_mae, 0.1)  # episodes: 0.1/3, 0.3/3, 0.3/3
    assert np.allclose(report.max_episode_mae_per_component, [0.1, 0.3, 0.3])


def test_save_load_round_trip_and_wrong_files(tmp_path):
    model = random_model(seed=10)
    path = save_mlp(tmp_path / "mlp.npz", model, metadata={"seed": 10})
    loaded, metadata = load_mlp(path, expected_input_dim=77)
    observation = torch.ones((1, 77))
    assert torch.equal(loaded(observation), model(observation)) and metadata["seed"] == 10
    with pytest.raises(ArtifactFileError, match="input size is 77, the adapter builds 70"):
        load_mlp(path, expected_input_dim=70)
    arrays = {name: value.numpy() for name, value in model.state_dict().items()}
    arrays["head.weight"] = np.zeros((3, 8))
    config = {"history_steps": 10, "hidden_sizes": [16, 64, 16], "layer_norm_epsilon": 1e-5}
    bad = write_artifact(tmp_path / "bad.npz", MLP_FILE_KIND, MLP_FORMAT_VERSION, arrays, {"mlp_config": config})
    expected_message = r"bad\.npz: array 'head.weight' has shape \(3, 8\), expected \(3, 16\)"
    with pytest.raises(ArtifactFileError, match=expected_message):
        load_mlp(bad)
    with pytest.raises(ArtifactFileError, match="holds a 'cheetah_adapt.dmdc_model'"):
        load_mlp(write_artifact(tmp_path / "dmdc.npz", "cheetah_adapt.dmdc_model", 1, {}, {}))
