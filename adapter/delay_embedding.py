"""Steady-state error and its delay embedding, the state of the DMDc error system (paper 3.2).

Layouts, fixed here once:

- velocity and error vectors are ``[yaw rate omega_z (rad/s), forward v_x (m/s), lateral v_y (m/s)]``
  in the heading frame, the layout of ``command_tape_t`` and of the MLP output;
- the error is ``e_t = v_ss_hat_t - v_t`` (MLP estimate minus state estimate);
- the delay embedding is **newest first**: ``z_t = [e_t, e_{t-1}, ..., e_{t-N_e+1}]``, so block ``k``
  (rows ``k*dim .. k*dim+dim-1``) holds ``e_{t-k}``. The paper writes the same blocks oldest first;
  only the order of the rows of A and B differs.
- transitions pair ``z_t`` with ``du_t``, the command offset applied from tick ``t`` to tick ``t+1``:
  ``z_{t+1} = A z_t + B du_t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ERROR_COMPONENTS: tuple[str, ...] = ("yaw_rate_radps", "forward_velocity_mps", "lateral_velocity_mps")
ERROR_DIM = len(ERROR_COMPONENTS)
DEFAULT_NUM_DELAYS = 10  # N_e of the paper: z in R^30 at the 50 Hz adapter rate (200 ms of history)


def steady_state_error(velocity_steady_state: np.ndarray, velocity_measured: np.ndarray) -> np.ndarray:
    """Return ``e = v_ss_hat - v`` for [omega_z, v_x, v_y] vectors (or stacks of them)."""
    return np.asarray(velocity_steady_state, dtype=np.float64) - np.asarray(velocity_measured, dtype=np.float64)


def delay_block(z: np.ndarray, age: int, dim: int = ERROR_DIM) -> np.ndarray:
    """Return ``e_{t-age}`` from a newest-first embedding ``z_t`` (last axis) as a view."""
    start = age * dim
    return z[..., start : start + dim]


class DelayEmbedding:
    """Shift buffer of the last ``n_delays`` error vectors, returned newest first as ``z_t``."""

    def __init__(self, n_delays: int = DEFAULT_NUM_DELAYS, dim: int = ERROR_DIM) -> None:
        if n_delays < 1 or dim < 1:
            raise ValueError(f"n_delays ({n_delays}) and dim ({dim}) must be at least 1")
        self.n_delays = n_delays
        self.dim = dim
        self._history = np.zeros((n_delays, dim))
        self._count = 0

    @property
    def state_dim(self) -> int:
        """Size of z, ``n_delays * dim``."""
        return self.n_delays * self.dim

    @property
    def ready(self) -> bool:
        """True once ``n_delays`` errors were pushed since the last reset (no zero padding left)."""
        return self._count >= self.n_delays

    def reset(self) -> None:
        """Forget all errors; z is zero-padded again until ``ready``."""
        self._history[:] = 0.0
        self._count = 0

    def push(self, error: np.ndarray) -> np.ndarray:
        """Add ``e_t`` and return a copy of ``z_t``; ages not yet seen are zero."""
        error = np.asarray(error, dtype=np.float64)
        if error.shape != (self.dim,):
            raise ValueError(f"error must have shape ({self.dim},), got {error.shape}")
        self._history[1:] = self._history[:-1]
        self._history[0] = error
        self._count = min(self._count + 1, self.n_delays)
        return self._history.reshape(-1).copy()

    def count_push(self) -> None:
        """Count a push a kernel made in place on ``delays`` (the fused tick, adapter.tick_kernel.learn_step)."""
        self._count = min(self._count + 1, self.n_delays)

    @property
    def delays(self) -> np.ndarray:
        """The errors kept, newest first (n_delays, dim): the buffer itself, for a kernel that pushes in place."""
        return self._history

    def current(self) -> np.ndarray:
        """Return a copy of the current ``z_t`` without pushing."""
        return self._history.reshape(-1).copy()


def embed_sequence(errors: np.ndarray, n_delays: int = DEFAULT_NUM_DELAYS) -> np.ndarray:
    """Embed a (T, dim) error sequence into (T - n_delays + 1, n_delays*dim); row r is z at t = r + n_delays - 1."""
    errors = np.asarray(errors, dtype=np.float64)
    num_steps = errors.shape[0] - n_delays + 1
    if errors.ndim != 2 or num_steps < 1:
        raise ValueError(f"need a (T, dim) sequence with T >= {n_delays}, got shape {errors.shape}")
    ages = [errors[n_delays - 1 - age : n_delays - 1 - age + num_steps] for age in range(n_delays)]
    return np.concatenate(ages, axis=1)


@dataclass(frozen=True, eq=False)  # holds arrays: compare fields explicitly
class Snapshots:
    """DMDc regression data (paper eq. 2), one column per transition ``z_t, du_t -> z_{t+1}``."""

    inputs: np.ndarray  # Z = [z_t; du_t], shape (n + m, K)
    next_states: np.ndarray  # z_{t+1}, shape (n, K): the z rows of the paper's Z'

    @property
    def num_transitions(self) -> int:
        """Number of transitions K."""
        return self.inputs.shape[1]


def embed_segments(
    errors: np.ndarray, command_offsets: np.ndarray, segment_id: np.ndarray, n_delays: int = DEFAULT_NUM_DELAYS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Embed raw (e_t, du_t) records per segment, dropping each segment's first n_delays-1 ticks."""
    errors, command_offsets, segment_id = _check_records(errors, command_offsets, segment_id)
    z_parts, du_parts, id_parts = [], [], []
    for start, stop in _segment_bounds(segment_id):
        if stop - start < n_delays:
            continue
        z_parts.append(embed_sequence(errors[start:stop], n_delays))
        du_parts.append(command_offsets[start + n_delays - 1 : stop])
        id_parts.append(segment_id[start + n_delays - 1 : stop])
    if not z_parts:
        raise ValueError(f"no segment is longer than n_delays = {n_delays} ticks")
    return np.concatenate(z_parts), np.concatenate(du_parts), np.concatenate(id_parts)


def snapshot_matrices(states: np.ndarray, command_offsets: np.ndarray, segment_id: np.ndarray) -> Snapshots:
    """Build Z and Z' from (N, n) states z_t, (N, m) offsets du_t and (N,) segment ids; no cross-segment pairs."""
    states, command_offsets, segment_id = _check_records(states, command_offsets, segment_id)
    same_segment = segment_id[1:] == segment_id[:-1]
    current = np.flatnonzero(same_segment)
    if current.size == 0:
        raise ValueError("no transition inside a segment: every segment has a single sample")
    inputs = np.concatenate([states[current], command_offsets[current]], axis=1).T
    return Snapshots(inputs=np.ascontiguousarray(inputs), next_states=np.ascontiguousarray(states[current + 1].T))


def _check_records(
    values: np.ndarray, command_offsets: np.ndarray, segment_id: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convert and check that the three record arrays have matching lengths."""
    values = np.asarray(values, dtype=np.float64)
    command_offsets = np.asarray(command_offsets, dtype=np.float64)
    segment_id = np.asarray(segment_id)
    if values.ndim != 2 or command_offsets.ndim != 2 or segment_id.ndim != 1:
        raise ValueError("expected (N, n) values, (N, m) command offsets and (N,) segment ids")
    if not values.shape[0] == command_offsets.shape[0] == segment_id.shape[0]:
        raise ValueError(
            f"record lengths differ: {values.shape[0]} values, {command_offsets.shape[0]} offsets, "
            f"{segment_id.shape[0]} segment ids"
        )
    return values, command_offsets, segment_id


def _segment_bounds(segment_id: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) ranges of runs of equal consecutive segment ids."""
    changes = np.flatnonzero(segment_id[1:] != segment_id[:-1]) + 1
    edges = np.concatenate([[0], changes, [segment_id.shape[0]]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))
