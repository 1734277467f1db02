"""Recorded convex MPC problems: the in-process simulation run under a few commands, every solve kept.

The simulation keeps its own sparse `ConvexMpc`; a wrapper around its `solve` copies each problem
before passing it on, so a recording is deterministic for a seed and can be replayed into any solver.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robot_sim.cmpc import MpcProblem
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

# Commands [wz rad/s, vx m/s, vy m/s]: trot, turn, lateral, and a mixed one.
RECORDING_COMMANDS = {
    "trot": (0.0, 1.0, 0.0),
    "turn": (0.8, 0.5, 0.0),
    "lateral": (0.0, 0.0, 0.4),
    "mixed": (0.5, 1.0, 0.2),
}
PROBLEMS_PER_COMMAND = 150
RECORDING_SEED = 0


class _RecordingMpc:
    """Wraps an MPC's solve to keep a copy of each problem it is given."""

    def __init__(self, solve):
        self._solve, self.problems = solve, []

    def __call__(self, problem: MpcProblem) -> np.ndarray:
        copied = {field.name: np.copy(getattr(problem, field.name)) for field in dataclasses.fields(problem)}
        copied["yaw"] = float(problem.yaw)
        self.problems.append(MpcProblem(**copied))
        return self._solve(problem)


def record_problems(command: tuple[float, float, float], count: int, seed: int = RECORDING_SEED) -> list[MpcProblem]:
    """The first `count` MPC problems of a run under one command (fewer if the robot falls)."""
    sim = build_simulation(load_scenario(), seed=seed)
    sim.reset()
    recorder = _RecordingMpc(sim.locomotion.mpc.solve)
    sim.locomotion.mpc.solve = recorder
    command_array = np.array(command, dtype=float)
    while len(recorder.problems) < count and not sim.fallen:
        sim.step(command_array)
    return recorder.problems[:count]


def record_all(per_command: int = PROBLEMS_PER_COMMAND, seed: int = RECORDING_SEED) -> dict[str, list[MpcProblem]]:
    """Problems of every recording command, by command name."""
    return {name: record_problems(command, per_command, seed) for name, command in RECORDING_COMMANDS.items()}
