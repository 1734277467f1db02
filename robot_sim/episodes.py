"""Episodes of the simulated robot: the paper's command distribution and a recorded constant-command run.

Used by the walk check, the data collection and the tests, so they all draw commands and count
falls the same way. `run_episodes` runs many such episodes at once on a `BatchedSimulation` and
gives the records `run_episode` gives for each (identical arrays; tests/test_batch.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.batch import SimulationCache
from robot_sim.batched_simulation import batch_refusal
from robot_sim.scenario import ScenarioConfig

RECORD_COLUMNS = 14  # time, command (3), contact phase (4), estimated (3), true (3)


@dataclass(frozen=True)
class CommandDistribution:
    """Gaussian over [wz rad/s, vx m/s, vy m/s] (paper section 3.1), clipped to ``limit`` unless it is None.

    The paper draws from the Gaussian unclipped and discards the episodes that fall
    (``limit=None``); the default clips to the range the trot supports, as the walk check does.
    """

    mean: tuple[float, float, float] = (0.0, 0.5, 0.0)
    variance: tuple[float, float, float] = (0.33, 0.5, 0.33)
    # The range the convex MPC trot supports on flat ground, checked by tools.pipeline.walk_check.
    limit: tuple[float, float, float] | None = (1.0, 1.5, 0.6)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """One command drawn (and clipped when there is a limit)."""
        draw = rng.normal(self.mean, np.sqrt(self.variance))
        if self.limit is None:
            return draw
        return np.clip(draw, -np.array(self.limit), np.array(self.limit))


@dataclass(frozen=True)
class EpisodeRecord:
    """Per-tick arrays of one episode (control rate)."""

    time_s: np.ndarray  # (T,)
    command: np.ndarray  # (T, 3) total command executed [wz, vx, vy]
    contact_phase: np.ndarray  # (T, 4)
    estimated: np.ndarray  # (T, 3) estimated [wz world, vx body, vy body]
    true: np.ndarray  # (T, 3) true [wz world, vx body, vy body]; NaN when run without ground truth
    fall_reason: str | None
    fall_time_s: float | None = None  # locomotion time of the tick in which the robot fell


def _record(data: np.ndarray, fall_reason: str | None, fall_time_s: float | None) -> EpisodeRecord:
    """An episode record from its (T, 14) rows."""
    data = data.reshape(-1, RECORD_COLUMNS)
    return EpisodeRecord(data[:, 0], data[:, 1:4], data[:, 4:8], data[:, 8:11], data[:, 11:14], fall_reason,
                         fall_time_s)


def run_episode(scenario: ScenarioConfig, seed: int, command: np.ndarray, duration_s: float,
                record_every: int = 1, simulations: SimulationCache | None = None,
                truth: bool = True) -> EpisodeRecord:
    """Stand up, then hold one command for ``duration_s``; record every ``record_every`` control ticks.

    ``simulations`` lets a worker reuse its simulations across episodes (same trajectories);
    without ``truth`` the true columns are NaN and ground truth is not read.
    """
    sim, state = (simulations or SimulationCache()).start(scenario, seed)
    ticks = int(round(duration_s / sim.control_dt))
    rows = []
    command = np.asarray(command, dtype=float)
    fall_time_s = None
    for tick in range(ticks):
        state = sim.step(command)
        if sim.fallen:
            fall_time_s = float(state.time_s)
            break
        if tick % record_every == 0:
            est = state.estimate
            rows.append((
                state.time_s, *state.command_total, *state.contact_phase,
                est.omega_world[2], est.velocity_body[0], est.velocity_body[1], *_true_velocity(sim, truth),
            ))
    return _record(np.array(rows, dtype=float), sim.fall, fall_time_s)


def _true_velocity(sim, truth: bool) -> np.ndarray:
    """Ground-truth [wz world, vx body, vy body] of a simulation, or NaN without ``truth``."""
    if not truth:
        return np.full(3, np.nan)
    state = sim.ground_truth()
    return np.array([state.omega_world_rps[2], state.velocity_body_mps[0], state.velocity_body_mps[1]])


def run_episodes(scenario: ScenarioConfig, seeds: list[int], commands: np.ndarray, duration_s: float,
                 record_every: int = 1, simulations: SimulationCache | None = None,
                 truth: bool = True) -> list[EpisodeRecord]:
    """`run_episode` for each (seed, command) pair, run together on one batch; the same records.

    A scenario that cannot be batched (`batched_simulation.batch_refusal`) runs its episodes one by one.
    """
    simulations = simulations or SimulationCache()
    commands = np.asarray(commands, dtype=float).reshape(-1, 3)
    if len(seeds) != len(commands):
        raise ValueError(f"{len(seeds)} seeds and {len(commands)} commands; give one command per seed")
    if not seeds:
        return []
    if batch_refusal(scenario, simulations.backend) is not None:
        return [run_episode(scenario, seed, command, duration_s, record_every, simulations, truth)
                for seed, command in zip(seeds, commands)]
    batch = simulations.batch(scenario, len(seeds))
    batch.start(list(seeds))
    operator = np.zeros((batch.size, 3))
    operator[:len(seeds)] = commands
    return _run_batch(batch, operator, len(seeds), int(round(duration_s / batch.control_dt)), record_every, truth)


def _run_batch(batch, commands: np.ndarray, episodes: int, ticks: int, record_every: int,
               truth: bool) -> list[EpisodeRecord]:
    """Step a started batch for ``ticks`` and record its first ``episodes`` robots as `run_episode` does."""
    data = np.full((episodes, (ticks + record_every - 1) // record_every, RECORD_COLUMNS), np.nan)
    samples = np.zeros(episodes, dtype=int)
    fall_times: dict[int, float] = {}
    for tick in range(ticks):
        time_s, phase = batch.time_s, batch.contact_phase()  # what the tick publishes, before it steps
        fell = batch.step(commands)
        fall_times.update((i, time_s) for i in np.flatnonzero(fell[:episodes]).tolist())
        if tick % record_every == 0:
            recording = np.flatnonzero(batch.active[:episodes])
            row = data[recording, tick // record_every]
            row[:, 0], row[:, 1:4], row[:, 4:8] = time_s, batch.command[recording], phase
            row[:, 8:11] = batch.velocity()[recording]
            for offset, i in enumerate(recording.tolist()):
                row[offset, 11:14] = _true_velocity(batch.simulations[i], truth)
            data[recording, tick // record_every] = row
            samples[recording] += 1
        if not batch.active.any():
            break
    return [_record(data[i, :samples[i]], batch.simulations[i].fall, fall_times.get(i)) for i in range(episodes)]
