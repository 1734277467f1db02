"""Steady-state velocity MLP (paper 3.1): torch model for training, numpy copy for the 50 Hz tick, files.

Input ``o = [u_{t-H:t}, c_{t-H:t}]`` flattened by ``flatten_observation``: the (H+1, 3) command history
``[omega_z, v_x, v_y]`` oldest row first, then the (H+1, 4) contact phases (FR, FL, HR, HL) oldest row
first: 77 numbers for H = 10. Output ``v_ss_hat = [omega_z, v_x, v_y]`` (rad/s, m/s, m/s).

Layers for hidden sizes (16, 64, 16), following "ReLU after the first two layers, LayerNorm after the
last two" literally (the middle layer gets both, ReLU first):

    Linear(77, 16) -> ReLU -> Linear(16, 64) -> ReLU -> LayerNorm(64) -> Linear(64, 16) -> LayerNorm(16)
    = psi (the embedding, 16) -> Linear(16, 3) = last layer

Parameters: 1,248 + 1,088 + 128 + 1,040 + 32 + 51 = 3,587, not the paper's 7,635. The paper's three
counts (6,627 / 7,635 / 8,755 for H = 1 / 10 / 20) grow by exactly 112 = 7 x 16 per history step and
are all reproduced by H input samples (not H+1) and hidden sizes (16, 64, 64, 16), e.g.
``count_parameters(MlpConfig(history_steps=9, hidden_sizes=(16, 64, 64, 16))) == 7635``; this module
keeps the architecture the text describes and makes the sizes configurable.

Inputs and outputs are standardised with statistics stored in the model (and its file). Online
finetuning of the last layer lives in ``adapter.mlp_finetune``.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

from adapter.artifact_io import require_array, write_artifact
from adapter.mlp_numpy import (  # noqa: F401 - the model's sizes and numpy copy live there (torch-free); re-exported
    COMMAND_DIM, CONFIG_METADATA_KEY, CONTACT_DIM, MLP_FILE_KIND, MLP_FORMAT_VERSION, MLP_REMEDY, NUM_NORM_LAYERS,
    NUM_RELU_LAYERS, OUTPUT_DIM, MlpConfig, MlpNumpy, config_from_metadata, flatten_observation, read_mlp_artifact)

MIN_STANDARD_DEVIATION = 1e-6  # floor for standardising a (nearly) constant input or output


def count_parameters(config: MlpConfig) -> int:
    """Number of trainable parameters implied by ``config`` (weights, biases, LayerNorm gains and shifts)."""
    sizes = (config.input_dim, *config.hidden_sizes, OUTPUT_DIM)
    linear = sum(fan_in * fan_out + fan_out for fan_in, fan_out in zip(sizes[:-1], sizes[1:]))
    norms = sum(2 * width for width in config.hidden_sizes[-NUM_NORM_LAYERS:])
    return linear + norms


class SteadyStateMlp(nn.Module):
    """Torch steady-state MLP with stored input/output standardisation (raw units in, raw units out)."""

    def __init__(self, config: MlpConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        width = config.input_dim
        num_hidden = len(config.hidden_sizes)
        for index, size in enumerate(config.hidden_sizes):
            layers.append(nn.Linear(width, size))
            if index < NUM_RELU_LAYERS:
                layers.append(nn.ReLU())
            if index >= num_hidden - NUM_NORM_LAYERS:
                layers.append(nn.LayerNorm(size, eps=config.layer_norm_epsilon))
            width = size
        self.hidden = nn.Sequential(*layers)
        self.head = nn.Linear(width, OUTPUT_DIM)
        self.register_buffer("input_mean", torch.zeros(config.input_dim))
        self.register_buffer("input_scale", torch.ones(config.input_dim))
        self.register_buffer("output_mean", torch.zeros(OUTPUT_DIM))
        self.register_buffer("output_scale", torch.ones(OUTPUT_DIM))

    def set_normalisation(self, observations: np.ndarray, targets: np.ndarray) -> None:
        """Store mean and standard deviation (floored) of training inputs and targets."""
        for prefix, values in (("input", observations), ("output", targets)):
            mean = np.mean(values, axis=0)
            scale = np.maximum(np.std(values, axis=0), MIN_STANDARD_DEVIATION)
            getattr(self, f"{prefix}_mean").copy_(torch.as_tensor(mean))
            getattr(self, f"{prefix}_scale").copy_(torch.as_tensor(scale))

    def embedding(self, observations: torch.Tensor) -> torch.Tensor:
        """psi: the last hidden layer's output (after its LayerNorm), shape (..., embedding_dim)."""
        return self.hidden((observations - self.input_mean) / self.input_scale)

    def forward_standardised(self, observations: torch.Tensor) -> torch.Tensor:
        """Prediction in standardised output units (the training loss space)."""
        return self.head(self.embedding(observations))

    def standardise_targets(self, targets: torch.Tensor) -> torch.Tensor:
        """Map raw targets to standardised output units."""
        return (targets - self.output_mean) / self.output_scale

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Steady-state velocity estimate in raw units, shape (..., 3)."""
        return self.forward_standardised(observations) * self.output_scale + self.output_mean

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(parameter.numel() for parameter in self.parameters() if parameter.requires_grad)


def save_mlp(
    path: str | pathlib.Path, model: SteadyStateMlp, metadata: Mapping[str, object] | None = None
) -> pathlib.Path:
    """Write config, weights and standardisation to a versioned ``.npz`` file."""
    arrays = {name: value.detach().cpu().numpy() for name, value in model.state_dict().items()}
    config = dataclasses.asdict(model.config)
    metadata = {**(metadata or {}), CONFIG_METADATA_KEY: config}
    return write_artifact(path, MLP_FILE_KIND, MLP_FORMAT_VERSION, arrays, metadata)


def load_mlp(
    path: str | pathlib.Path, expected_input_dim: int | None = None
) -> tuple[SteadyStateMlp, dict[str, object]]:
    """Read a model saved by ``save_mlp``; raise ArtifactFileError naming the file on any mismatch."""
    arrays, metadata, config = read_mlp_artifact(path, expected_input_dim)
    model = SteadyStateMlp(config)
    state = {
        name: torch.as_tensor(require_array(path, arrays, name, tuple(value.shape), MLP_REMEDY), dtype=value.dtype)
        for name, value in model.state_dict().items()
    }
    model.load_state_dict(state)
    model.eval()
    return model, metadata
