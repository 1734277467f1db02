"""Episodes of the simulated robot: the paper's command distribution and a recorded constant-command run.

Used by the walk check, the data collection and the tests, so they all draw commands and count
falls the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.scenario import ScenarioConfig
from robot_sim.batch import SimulationCache


@dataclass(frozen=True)
class CommandDistribution:
    """Gaussian over [wz rad/s, vx m/s, vy m/s] (paper section 3.1), clipped to ``limit`` unless it is None.

    The paper draws from the Gaussian unclipped and discards the episodes that fall
    (``limit=None``); the default clips to the range the trot supports, as the walk check does.
    """

    mean: tuple[float, float, float] = (0.0, 0.5, 0.0)
    variance: tuple[float, float, float] = (0.33, 0.5, 0.33)
    # The range the convex MPC trot supports on flat ground, checked by tools.walk_check.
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
    true: np.ndarray  # (T, 3) true [wz world, vx body, vy body]
    fall_reason: str | None


def run_episode(scenario: ScenarioConfig, seed: int, command: np.ndarray, duration_s: float,
                record_every: int = 1, simulations: SimulationCache | None = None) -> EpisodeRecord:
    """Stand up, then hold one command for ``duration_s``; record every ``record_every`` control ticks.

    ``simulations`` lets a worker reuse its simulations across episodes (same trajectories).
    """
    sim, state = (simulations or SimulationCache()).start(scenario, seed)
    ticks = int(round(duration_s / sim.control_dt))
    rows = []
    command = np.asarray(command, dtype=float)
    for tick in range(ticks):
        state = sim.step(command)
        if sim.fallen:
            break
        if tick % record_every == 0:
            truth = sim.ground_truth()
            est = state.estimate
            rows.append((
                state.time_s, *state.command_total, *state.contact_phase,
                est.omega_world[2], est.velocity_body[0], est.velocity_body[1],
                truth.omega_world_rps[2], truth.velocity_body_mps[0], truth.velocity_body_mps[1],
            ))
    data = np.array(rows, dtype=float).reshape(-1, 14)
    return EpisodeRecord(data[:, 0], data[:, 1:4], data[:, 4:8], data[:, 8:11], data[:, 11:14], sim.fall)
