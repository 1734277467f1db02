"""Recorded convex MPC problems: the in-process simulation run under a few commands, every solve kept.

The simulation keeps its own sparse `ConvexMpc`; a wrapper around its `solve` copies each problem
before passing it on, so a recording is deterministic for a seed and can be replayed into any solver.
The reference answer is the sparse QP of `ConvexMpc` solved tight (OSQP at 1e-10, fresh workspace per
problem): another formulation and another algorithm than the dense active-set solvers it checks.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robot_sim.cmpc import ConvexMpc, ConvexMpcConfig, MpcProblem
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
TIGHT_EPS = 1e-10  # OSQP abs. and rel. tolerance of the reference solve
TIGHT_MAX_ITER = 200_000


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


def recording_control_dt_s() -> float:
    """Control period of the recorded runs (the scenario's), which sets the MPC step."""
    return load_scenario().control_dt_s


def tight_reference_forces(problems: list[MpcProblem], control_dt_s: float,
                           config: ConvexMpcConfig | None = None) -> np.ndarray:
    """(n, 4, 3) first-step forces of each problem from a tight sparse solve, no warm start."""
    tight = dataclasses.replace(config or ConvexMpcConfig(), solver_eps=TIGHT_EPS, solver_max_iter=TIGHT_MAX_ITER)
    forces = []
    for number, problem in enumerate(problems):
        reference = ConvexMpc(tight, control_dt_s)
        forces.append(reference.solve(problem))
        if reference.failures:
            raise RuntimeError(f"the tight reference solve failed on problem {number}")
    return np.array(forces)
