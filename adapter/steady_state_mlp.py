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
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from adapter.artifact_io import ArtifactFileError, read_artifact, require_array, write_artifact

COMMAND_DIM = 3  # [omega_z (rad/s), v_x (m/s), v_y (m/s)]
CONTACT_DIM = 4  # contact phase of FR, FL, HR, HL in [0, 1)
OUTPUT_DIM = 3  # [omega_z, v_x, v_y] steady-state estimate
NUM_RELU_LAYERS = 2  # ReLU after the first two hidden layers
NUM_NORM_LAYERS = 2  # LayerNorm after the last two hidden layers
MIN_STANDARD_DEVIATION = 1e-6  # floor for standardising a (nearly) constant input or output
MLP_FILE_KIND = "cheetah_adapt.steady_state_mlp"
MLP_FORMAT_VERSION = 1
MLP_REMEDY = "retrain with adapter.train_mlp and save with adapter.steady_state_mlp.save_mlp"
CONFIG_METADATA_KEY = "mlp_config"


@dataclass(frozen=True)
class MlpConfig:
    """Sizes of the steady-state MLP."""

    history_steps: int = 10  # H: the input holds H+1 samples, 100 ms of history at 100 Hz
    hidden_sizes: tuple[int, ...] = (16, 64, 16)
    layer_norm_epsilon: float = 1e-5

    @property
    def input_dim(self) -> int:
        """(H+1) * (3 + 4) = 77 for H = 10."""
        return (self.history_steps + 1) * (COMMAND_DIM + CONTACT_DIM)

    @property
    def embedding_dim(self) -> int:
        """Size of psi, the output of the last hidden layer."""
        return self.hidden_sizes[-1]


def flatten_observation(command_history: np.ndarray, contact_history: np.ndarray) -> np.ndarray:
    """Flatten (H+1, 3) commands and (H+1, 4) contact phases, oldest first, into the MLP input."""
    return np.concatenate([np.ravel(command_history), np.ravel(contact_history)])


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


@dataclass(frozen=True, eq=False)  # holds arrays
class _NumpyLayer:
    """One hidden layer of the numpy copy: affine, optional ReLU, optional LayerNorm (gain, shift)."""

    weight: np.ndarray
    bias: np.ndarray
    relu: bool
    norm_gain: np.ndarray | None
    norm_shift: np.ndarray | None


class MlpNumpy:
    """Float64 numpy copy of a SteadyStateMlp for batch-1 inference in the adapter tick."""

    def __init__(self, model: SteadyStateMlp) -> None:
        self.config = model.config
        tensors = {name: value.detach().double().numpy().copy() for name, value in model.state_dict().items()}
        input_scale = tensors["input_scale"]
        self._layers = self._collect_layers(model, tensors)
        first = self._layers[0]
        # Standardisation folded into the first layer: W (x - mean) / scale + b.
        folded_weight = first.weight / input_scale
        folded_bias = first.bias - folded_weight @ tensors["input_mean"]
        self._layers[0] = dataclasses.replace(first, weight=folded_weight, bias=folded_bias)
        self.head_weight = tensors["head.weight"].T * tensors["output_scale"]  # (p, 3), raw output units
        self.head_bias = tensors["head.bias"] * tensors["output_scale"] + tensors["output_mean"]
        self._epsilon = self.config.layer_norm_epsilon

    @staticmethod
    def _collect_layers(model: SteadyStateMlp, tensors: Mapping[str, np.ndarray]) -> list[_NumpyLayer]:
        """Walk the torch Sequential and group Linear / ReLU / LayerNorm into layers."""
        layers: list[_NumpyLayer] = []
        for name, module in model.hidden.named_children():
            if isinstance(module, nn.Linear):
                weight, bias = tensors[f"hidden.{name}.weight"], tensors[f"hidden.{name}.bias"]
                layers.append(_NumpyLayer(weight, bias, relu=False, norm_gain=None, norm_shift=None))
            elif isinstance(module, nn.ReLU):
                layers[-1] = dataclasses.replace(layers[-1], relu=True)
            elif isinstance(module, nn.LayerNorm):
                gain, shift = tensors[f"hidden.{name}.weight"], tensors[f"hidden.{name}.bias"]
                layers[-1] = dataclasses.replace(layers[-1], norm_gain=gain, norm_shift=shift)
        return layers

    def embedding(self, observation: np.ndarray) -> np.ndarray:
        """psi for one (input_dim,) observation."""
        activation = observation
        for layer in self._layers:
            activation = layer.weight @ activation + layer.bias
            if layer.relu:
                activation = np.maximum(activation, 0.0)
            if layer.norm_gain is not None:
                centred = activation - activation.mean()
                variance = centred @ centred / centred.size
                activation = centred * (layer.norm_gain / np.sqrt(variance + self._epsilon)) + layer.norm_shift
        return activation

    def head(self, embedding: np.ndarray) -> np.ndarray:
        """The pretrained last layer in raw units: ``v_ss_hat = W^T psi + b``."""
        return embedding @ self.head_weight + self.head_bias

    def last_layer_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the last layer in raw output units: W (embedding_dim, 3) and b (3,)."""
        return self.head_weight.copy(), self.head_bias.copy()

    def predict(self, observation: np.ndarray) -> np.ndarray:
        """Steady-state velocity estimate [omega_z, v_x, v_y] for one observation."""
        return self.head(self.embedding(observation))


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
    arrays, metadata = read_artifact(path, MLP_FILE_KIND, MLP_FORMAT_VERSION, MLP_REMEDY)
    raw_config = metadata.get(CONFIG_METADATA_KEY)
    try:
        config = MlpConfig(**{**raw_config, "hidden_sizes": tuple(raw_config["hidden_sizes"])})
    except (TypeError, KeyError) as error:
        problem = f"missing or invalid '{CONFIG_METADATA_KEY}' ({error})"
        raise ArtifactFileError(f"{path}: {problem}; {MLP_REMEDY}") from error
    if expected_input_dim is not None and config.input_dim != expected_input_dim:
        raise ArtifactFileError(
            f"{path}: model input size is {config.input_dim}, the adapter builds {expected_input_dim} "
            f"(check history_steps); {MLP_REMEDY}"
        )
    model = SteadyStateMlp(config)
    state = {
        name: torch.as_tensor(require_array(path, arrays, name, tuple(value.shape), MLP_REMEDY), dtype=value.dtype)
        for name, value in model.state_dict().items()
    }
    model.load_state_dict(state)
    model.eval()
    return model, metadata
