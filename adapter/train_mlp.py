"""Training of the steady-state MLP as in paper 3.1: AdamW, batch 32, 15,000 iterations, lr 1e-3 x0.1 on plateau.

Data are split by episode (train / validation / test), never by sample, so that test episodes are
unseen commands. The metric is the paper's: the maximum over test episodes of the per-episode mean
absolute error (averaged over [omega_z, v_x, v_y]); the per-component maxima are reported too.
The loss is the mean squared error in standardised output units; the checkpoint with the lowest
validation loss is kept. Training is deterministic for a given seed (and torch thread count).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from adapter.steady_state_mlp import MIN_STANDARD_DEVIATION, OUTPUT_DIM, MlpConfig, SteadyStateMlp

MIN_EPISODES = 3  # one each for train, validation and test
LR_SCHEDULES = ("plateau", "cosine", "constant")


@dataclass(frozen=True)
class TrainConfig:
    """Optimiser, schedule, split and seed of one training run."""

    iterations: int = 15_000
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 1e-2  # AdamW decoupled weight decay (torch default)
    plateau_factor: float = 0.1  # lr multiplier when the validation loss plateaus
    plateau_patience: int = 4  # evaluations without improvement before the lr is reduced
    evaluation_interval: int = 250  # iterations between validation evaluations
    min_learning_rate: float = 1e-6
    validation_fraction: float = 0.15  # share of episodes
    test_fraction: float = 0.15  # share of episodes
    seed: int = 0
    # Ablation options (tools.paper.train_ablation); the defaults are the paper's recipe above.
    normalise_inputs: bool = True  # standardise each input column by the training rows (False: raw inputs)
    lr_schedule: str = "plateau"  # "plateau" (x plateau_factor on a validation plateau), "cosine" or "constant"
    early_stopping_patience: int | None = None  # stop after this many evaluations without a better validation loss

    def __post_init__(self) -> None:
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}; choose one of {LR_SCHEDULES}")
        if self.early_stopping_patience is not None and self.early_stopping_patience < 1:
            raise ValueError(f"early_stopping_patience must be at least 1 or None, got {self.early_stopping_patience}")


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class EpisodeSplit:
    """Episode ids of each part."""

    train: np.ndarray
    validation: np.ndarray
    test: np.ndarray


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class MaeReport:
    """Per-episode mean absolute errors and the paper's max-over-episodes metric (raw units)."""

    episode_ids: np.ndarray  # (E,)
    episode_mae: np.ndarray  # (E, 3): per-episode MAE of omega_z (rad/s), v_x (m/s), v_y (m/s)
    max_episode_mae: float  # max over episodes of the per-episode MAE averaged over components
    max_episode_mae_per_component: np.ndarray  # (3,): max over episodes, per component


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class TrainResult:
    """The trained model (best validation checkpoint), the split and the metrics."""

    model: SteadyStateMlp
    split: EpisodeSplit
    test_report: MaeReport
    validation_history: list[tuple[int, float, float]]  # (iteration, validation loss, learning rate)
    best_iteration: int


class LazyWindows:
    """The rows of ``adapter.mlp_windows.episode_windows``, cut from the episode arrays only when indexed.

    A 12,000-episode dataset holds 9.6 million windows (3 GB at H = 10, 5.6 GB at H = 20); this
    keeps only the episodes and builds each minibatch's rows on demand, in the same layout.
    """

    def __init__(self, command: np.ndarray, contact: np.ndarray, first_target: int, history_steps: int):
        self.command, self.contact = command, contact
        self.first_target, self.offsets = first_target, np.arange(-history_steps, 1)
        self.per_episode = command.shape[1] - first_target
        self.shape = (command.shape[0] * self.per_episode, (history_steps + 1) * (command.shape[2] + contact.shape[2]))

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, rows: np.ndarray) -> np.ndarray:
        """Observation rows (len(rows), input_dim) as float32."""
        episode, step = np.divmod(np.asarray(rows), self.per_episode)
        samples = (self.first_target + step)[:, None] + self.offsets
        commands = self.command[episode[:, None], samples].reshape(len(episode), -1)
        contacts = self.contact[episode[:, None], samples].reshape(len(episode), -1)
        return np.concatenate([commands, contacts], axis=1).astype(np.float32, copy=False)


def column_moments(observations, rows: np.ndarray, chunk: int = 200_000) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of each column over ``rows``, two passes in chunks (float64)."""
    chunks = [rows[start:start + chunk] for start in range(0, rows.size, chunk)]
    mean = sum(observations[part].astype(np.float64).sum(axis=0) for part in chunks) / rows.size
    variance = sum(((observations[part] - mean) ** 2).sum(axis=0) for part in chunks) / rows.size
    return mean, np.sqrt(variance)


def split_episodes(
    episode_id: np.ndarray, validation_fraction: float, test_fraction: float, rng: np.random.Generator
) -> EpisodeSplit:
    """Shuffle the distinct episode ids and cut them into train / validation / test (each at least one)."""
    episodes = rng.permutation(np.unique(episode_id))
    if episodes.size < MIN_EPISODES:
        raise ValueError(f"need at least {MIN_EPISODES} episodes to split, got {episodes.size}")
    num_test = max(1, round(test_fraction * episodes.size))
    num_validation = max(1, round(validation_fraction * episodes.size))
    if num_test + num_validation >= episodes.size:
        raise ValueError(f"fractions leave no training episode out of {episodes.size}")
    return EpisodeSplit(
        train=np.sort(episodes[num_test + num_validation :]),
        validation=np.sort(episodes[num_test : num_test + num_validation]),
        test=np.sort(episodes[:num_test]),
    )


def predict(model: SteadyStateMlp, observations: np.ndarray) -> np.ndarray:
    """Raw-unit predictions for a (N, input_dim) array, as float64."""
    with torch.no_grad():
        return model(torch.as_tensor(observations, dtype=torch.float32)).double().numpy()


def episode_mae_report(
    model: SteadyStateMlp, observations: np.ndarray, targets: np.ndarray, episode_id: np.ndarray
) -> MaeReport:
    """Per-episode MAE and its maximum over the episodes present in ``episode_id``."""
    absolute_error = np.abs(predict(model, observations) - targets)
    episodes, index = np.unique(episode_id, return_inverse=True)
    sums = np.zeros((episodes.size, OUTPUT_DIM))
    np.add.at(sums, index, absolute_error)
    episode_mae = sums / np.bincount(index)[:, None]
    return MaeReport(
        episode_ids=episodes,
        episode_mae=episode_mae,
        max_episode_mae=float(episode_mae.mean(axis=1).max()),
        max_episode_mae_per_component=episode_mae.max(axis=0),
    )


def train_steady_state_mlp(
    observations: np.ndarray, targets: np.ndarray, episode_id: np.ndarray, mlp_config: MlpConfig, config: TrainConfig,
    progress: bool = False,
) -> TrainResult:
    """Train on (N, input_dim) observations and (N, 3) targets split by episode; return the best model.

    With ``progress`` a tqdm bar on stderr counts the iterations."""
    if observations.shape != (targets.shape[0], mlp_config.input_dim) or targets.shape[1:] != (OUTPUT_DIM,):
        expected = f"(N, {mlp_config.input_dim}) and (N, {OUTPUT_DIM})"
        raise ValueError(f"expected {expected} arrays, got {observations.shape} and {targets.shape}")
    rng = np.random.default_rng(config.seed)
    split = split_episodes(episode_id, config.validation_fraction, config.test_fraction, rng)
    train_rows = np.flatnonzero(np.isin(episode_id, split.train))
    validation_rows = np.flatnonzero(np.isin(episode_id, split.validation))
    test_rows = np.flatnonzero(np.isin(episode_id, split.test))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        model = SteadyStateMlp(mlp_config)
    _set_normalisation(model, observations, targets, train_rows)
    if not config.normalise_inputs:
        model.input_mean.zero_()
        model.input_scale.fill_(1.0)
    train_targets = model.standardise_targets(torch.as_tensor(targets[train_rows], dtype=torch.float32))
    validation_inputs = torch.as_tensor(observations[validation_rows], dtype=torch.float32)
    validation_targets = model.standardise_targets(torch.as_tensor(targets[validation_rows], dtype=torch.float32))
    optimiser = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay, fused=True
    )  # fused: one kernel per step, about 1.7x faster than the default loop on this CPU
    scheduler = _scheduler(optimiser, config)
    history: list[tuple[int, float, float]] = []
    best_loss, best_iteration, best_state = np.inf, 0, _copy_state(model)
    batches = _batch_indices(train_rows.size, config.batch_size, rng)
    for iteration in tqdm(range(1, config.iterations + 1), desc="training", unit="it", file=sys.stderr,
                          disable=not progress, mininterval=1.0, leave=False):
        batch = next(batches)
        inputs = torch.as_tensor(observations[train_rows[batch]], dtype=torch.float32)  # rows cut per batch
        loss = torch.mean((model.forward_standardised(inputs) - train_targets[torch.as_tensor(batch)]) ** 2)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        if config.lr_schedule == "cosine":
            scheduler.step()
        if iteration % config.evaluation_interval == 0 or iteration == config.iterations:
            validation_loss = _mean_squared_error(model, validation_inputs, validation_targets)
            if config.lr_schedule == "plateau":
                scheduler.step(validation_loss)
            history.append((iteration, validation_loss, optimiser.param_groups[0]["lr"]))
            if validation_loss < best_loss:
                best_loss, best_iteration, best_state = validation_loss, iteration, _copy_state(model)
            if _stop_early(config, history, best_iteration):
                break
    model.load_state_dict(best_state)
    model.eval()
    report = episode_mae_report(model, observations[test_rows], targets[test_rows], episode_id[test_rows])
    return TrainResult(model, split, report, history, best_iteration)


def _scheduler(optimiser: torch.optim.Optimizer, config: TrainConfig):
    """The learning-rate schedule of ``config`` (None for a constant rate)."""
    if config.lr_schedule == "plateau":
        return torch.optim.lr_scheduler.ReduceLROnPlateau(optimiser, mode="min", factor=config.plateau_factor,
                                                          patience=config.plateau_patience,
                                                          min_lr=config.min_learning_rate)
    if config.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=config.iterations,
                                                          eta_min=config.min_learning_rate)
    return None


def _stop_early(config: TrainConfig, history: list[tuple[int, float, float]], best_iteration: int) -> bool:
    """Whether the validation loss has not improved for ``early_stopping_patience`` evaluations."""
    if config.early_stopping_patience is None:
        return False
    since_best = sum(iteration > best_iteration for iteration, _, _ in history)
    return since_best >= config.early_stopping_patience


def _set_normalisation(model: SteadyStateMlp, observations, targets: np.ndarray, train_rows: np.ndarray) -> None:
    """Normalise by the training rows: directly for an array, in chunks for ``LazyWindows``."""
    if isinstance(observations, np.ndarray):
        model.set_normalisation(observations[train_rows], targets[train_rows])
        return
    for prefix, (mean, scale) in (("input", column_moments(observations, train_rows)),
                                  ("output", column_moments(targets, train_rows))):
        getattr(model, f"{prefix}_mean").copy_(torch.as_tensor(mean))
        getattr(model, f"{prefix}_scale").copy_(torch.as_tensor(np.maximum(scale, MIN_STANDARD_DEVIATION)))


def _batch_indices(num_rows: int, batch_size: int, rng: np.random.Generator):
    """Endless minibatches: a fresh permutation of the training rows per epoch."""
    while True:
        order = rng.permutation(num_rows)
        for start in range(0, num_rows - batch_size + 1, batch_size):
            yield order[start : start + batch_size]
        if num_rows < batch_size:
            yield order


def _mean_squared_error(model: SteadyStateMlp, inputs: torch.Tensor, targets: torch.Tensor) -> float:
    """Validation loss in standardised units."""
    with torch.no_grad():
        return float(torch.mean((model.forward_standardised(inputs) - targets) ** 2))


def _copy_state(model: SteadyStateMlp) -> dict[str, torch.Tensor]:
    """Detached copy of the state dict (for the best checkpoint)."""
    return {name: value.detach().clone() for name, value in model.state_dict().items()}
