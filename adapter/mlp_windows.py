"""MLP observation windows [u_{t-H:t}, c_{t-H:t}] from 100 Hz sequences, offline and online alike.

Offline, `episode_windows` cuts recorded episodes into (observation, target) rows; online,
`HistoryWindow` keeps the last H+1 samples of the adapter's 100 Hz stream. Both flatten with
`adapter.steady_state_mlp.flatten_observation`, so the network sees the same layout in both.
"""

from __future__ import annotations

import numpy as np

from adapter.mlp_numpy import COMMAND_DIM, CONTACT_DIM, flatten_observation

MLP_RATE_HZ = 100.0  # the MLP's history samples


def episode_windows(command: np.ndarray, contact: np.ndarray, velocity: np.ndarray, time_s: np.ndarray,
                    history_steps: int, first_target_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows from (E, T, .) episode arrays: observations (N, (H+1) 7), targets (N, 3), episode index (N,).

    Targets are the samples at or after ``first_target_s``; each observation holds the H+1 samples
    ending at its target's time (so the history may reach back before ``first_target_s``).
    """
    episodes, samples = command.shape[:2]
    first = max(int(np.searchsorted(time_s, first_target_s - 1e-9)), history_steps)
    targets_per_episode = samples - first
    if targets_per_episode <= 0:
        raise ValueError(f"episodes of {samples} samples leave no target after {first_target_s} s "
                         f"with a history of {history_steps} steps")
    offsets = np.arange(-history_steps, 1)
    index = np.arange(first, samples)[:, None] + offsets  # (N_per_episode, H+1)
    commands = command[:, index].reshape(episodes * targets_per_episode, -1)
    contacts = contact[:, index].reshape(episodes * targets_per_episode, -1)
    observations = np.concatenate([commands, contacts], axis=1)
    targets = velocity[:, first:].reshape(-1, velocity.shape[2])
    episode_id = np.repeat(np.arange(episodes), targets_per_episode)
    return observations, targets, episode_id


class HistoryWindow:
    """The last H+1 command and contact samples, oldest first, for online inference."""

    def __init__(self, history_steps: int):
        self.size = history_steps + 1
        self._commands = np.zeros((self.size, COMMAND_DIM))
        self._contacts = np.zeros((self.size, CONTACT_DIM))
        self.count = 0

    def reset(self) -> None:
        """Forget all samples."""
        self.count = 0

    @property
    def ready(self) -> bool:
        """Whether H+1 samples have been pushed since the last reset."""
        return self.count >= self.size

    def push(self, command: np.ndarray, contact: np.ndarray) -> None:
        """Add the newest sample."""
        self._commands[:-1] = self._commands[1:]
        self._contacts[:-1] = self._contacts[1:]
        self._commands[-1] = command
        self._contacts[-1] = contact
        self.count += 1

    def observation(self) -> np.ndarray:
        """The flattened MLP input."""
        return flatten_observation(self._commands, self._contacts)


def sample_rows(times: np.ndarray, now_s: float, history_steps: int, tolerance_s: float) -> np.ndarray | None:
    """Rows of ``times`` nearest the MLP's 100 Hz sample times ending at ``now_s`` (the earlier of two equally
    near), or None while any sample time has no row within ``tolerance_s``."""
    if len(times) == 0:
        return None
    wanted = now_s - np.arange(history_steps, -1, -1) / MLP_RATE_HZ
    after = np.minimum(np.searchsorted(times, wanted), len(times) - 1)
    before = np.maximum(after - 1, 0)
    rows = np.where(np.abs(times[before] - wanted) <= np.abs(times[after] - wanted), before, after)
    if np.any(np.abs(times[rows] - wanted) > tolerance_s):
        return None
    return rows
