"""The steady-state MLP's sizes, layout and float64 numpy copy, without torch (the adapter's run-time side).

``adapter.steady_state_mlp`` holds the torch model for training and its files; the adapter's tick
needs only this module, so an adapter process never imports torch: ``load_mlp_numpy`` reads a
model file straight into ``MlpNumpy``. Layout and architecture are those of
``adapter.steady_state_mlp`` (its docstring): Linear -> ReLU on the first two hidden layers,
LayerNorm on the last two, psi the last hidden output, a linear head.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from adapter.artifact_io import ArtifactFileError, read_artifact, require_array

COMMAND_DIM = 3  # [omega_z (rad/s), v_x (m/s), v_y (m/s)]
CONTACT_DIM = 4  # contact phase of FR, FL, HR, HL in [0, 1)
OUTPUT_DIM = 3  # [omega_z, v_x, v_y] steady-state estimate
NUM_RELU_LAYERS = 2  # ReLU after the first two hidden layers
NUM_NORM_LAYERS = 2  # LayerNorm after the last two hidden layers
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


def layer_plan(config: MlpConfig) -> list[tuple[int, bool, int | None]]:
    """(Linear module index, ReLU after it, LayerNorm module index or None) of each hidden layer.

    The indices are those of ``SteadyStateMlp.hidden``, which is built by the same rule.
    """
    plan, index, count = [], 0, len(config.hidden_sizes)
    for layer in range(count):
        linear, relu = index, layer < NUM_RELU_LAYERS
        index += 1 + int(relu)
        norm = index if layer >= count - NUM_NORM_LAYERS else None
        index += int(norm is not None)
        plan.append((linear, relu, norm))
    return plan


@dataclass(frozen=True, eq=False)  # holds arrays
class NumpyLayer:
    """One hidden layer of the numpy copy: affine, optional ReLU, optional LayerNorm (gain, shift)."""

    weight: np.ndarray
    bias: np.ndarray
    relu: bool
    norm_gain: np.ndarray | None
    norm_shift: np.ndarray | None


def _float64(value) -> np.ndarray:
    """A torch tensor or an array as a float64 numpy copy (torch is not imported here)."""
    if hasattr(value, "detach"):
        value = value.detach().double().cpu().numpy()
    return np.array(value, dtype=np.float64)


class MlpNumpy:
    """Float64 numpy copy of a SteadyStateMlp for batch-1 inference in the adapter tick.

    ``model`` is a SteadyStateMlp or anything with its ``config`` and ``state_dict()`` (``MlpArrays``).
    """

    def __init__(self, model) -> None:
        self.config = model.config
        tensors = {name: _float64(value) for name, value in model.state_dict().items()}
        input_scale = tensors["input_scale"]
        self._layers = [
            NumpyLayer(tensors[f"hidden.{linear}.weight"], tensors[f"hidden.{linear}.bias"], relu,
                       None if norm is None else tensors[f"hidden.{norm}.weight"],
                       None if norm is None else tensors[f"hidden.{norm}.bias"])
            for linear, relu, norm in layer_plan(self.config)]
        first = self._layers[0]
        # Standardisation folded into the first layer: W (x - mean) / scale + b.
        folded_weight = first.weight / input_scale
        folded_bias = first.bias - folded_weight @ tensors["input_mean"]
        self._layers[0] = NumpyLayer(folded_weight, folded_bias, first.relu, first.norm_gain, first.norm_shift)
        self.head_weight = tensors["head.weight"].T * tensors["output_scale"]  # (p, 3), raw output units
        self.head_bias = tensors["head.bias"] * tensors["output_scale"] + tensors["output_mean"]
        self._epsilon = self.config.layer_norm_epsilon

    @property
    def layers(self) -> list[NumpyLayer]:
        """The hidden layers, standardisation folded into the first (for compiled copies)."""
        return list(self._layers)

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


@dataclass(frozen=True, eq=False)  # holds arrays
class MlpArrays:
    """A model file's config and state arrays, shaped like a SteadyStateMlp for ``MlpNumpy``."""

    config: MlpConfig
    arrays: Mapping[str, np.ndarray]

    def state_dict(self) -> Mapping[str, np.ndarray]:
        """The state arrays by the torch model's names."""
        return self.arrays


def config_from_metadata(path: str | pathlib.Path, metadata: Mapping[str, object]) -> MlpConfig:
    """The MlpConfig stored in a model file's metadata; ArtifactFileError naming the file if it is not there."""
    raw_config = metadata.get(CONFIG_METADATA_KEY)
    try:
        return MlpConfig(**{**raw_config, "hidden_sizes": tuple(raw_config["hidden_sizes"])})
    except (TypeError, KeyError) as error:
        problem = f"missing or invalid '{CONFIG_METADATA_KEY}' ({error})"
        raise ArtifactFileError(f"{path}: {problem}; {MLP_REMEDY}") from error


def state_shapes(config: MlpConfig) -> dict[str, tuple[int, ...]]:
    """Name and shape of every array a SteadyStateMlp of ``config`` keeps in its state."""
    shapes: dict[str, tuple[int, ...]] = {}
    width = config.input_dim
    for (linear, _, norm), size in zip(layer_plan(config), config.hidden_sizes):
        shapes[f"hidden.{linear}.weight"], shapes[f"hidden.{linear}.bias"] = (size, width), (size,)
        if norm is not None:
            shapes[f"hidden.{norm}.weight"], shapes[f"hidden.{norm}.bias"] = (size,), (size,)
        width = size
    shapes["head.weight"], shapes["head.bias"] = (OUTPUT_DIM, width), (OUTPUT_DIM,)
    for prefix, size in (("input", config.input_dim), ("output", OUTPUT_DIM)):
        shapes[f"{prefix}_mean"] = shapes[f"{prefix}_scale"] = (size,)
    return shapes


def read_mlp_artifact(path: str | pathlib.Path, expected_input_dim: int | None = None) -> tuple[dict, dict, MlpConfig]:
    """The arrays, metadata and config of a saved model; ArtifactFileError naming the file on a size mismatch."""
    arrays, metadata = read_artifact(path, MLP_FILE_KIND, MLP_FORMAT_VERSION, MLP_REMEDY)
    config = config_from_metadata(path, metadata)
    if expected_input_dim is not None and config.input_dim != expected_input_dim:
        raise ArtifactFileError(
            f"{path}: model input size is {config.input_dim}, the adapter builds {expected_input_dim} "
            f"(check history_steps); {MLP_REMEDY}"
        )
    return arrays, metadata, config


def load_mlp_numpy(path: str | pathlib.Path, expected_input_dim: int | None = None) -> tuple[MlpNumpy, dict]:
    """A model saved by ``save_mlp`` as an MlpNumpy, without torch; ArtifactFileError naming the file on a mismatch."""
    arrays, metadata, config = read_mlp_artifact(path, expected_input_dim)
    state = {name: require_array(path, arrays, name, shape, MLP_REMEDY) for name, shape in state_shapes(config).items()}
    return MlpNumpy(MlpArrays(config, state)), metadata
