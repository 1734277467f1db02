"""In-process closed-loop experiment runs: one picklable run description and the worker that runs a batch."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

from adapter.policy import make_policy
from robot_sim.batch import SimulationCache
from robot_sim.scenario import load_scenario
from tools.pipeline.closed_loop import CommandSchedule, run_closed_loop

RESULTS = pathlib.Path("results")


@dataclass(frozen=True)
class ExperimentRun:
    """One in-process closed-loop run; everything in it is picklable, so it can run in a worker."""

    policy_name: str
    schedule: CommandSchedule
    duration_s: float
    seed: int = 0
    scenario_path: str | None = None
    scenario_overrides: dict = field(default_factory=dict)
    policy_config: dict | None = None


def run_experiment(run: ExperimentRun, simulations: SimulationCache | None = None) -> tuple[dict, bool]:
    """One run; returns the 50 Hz arrays and whether the robot fell."""
    scenario = load_scenario(run.scenario_path, overrides=run.scenario_overrides)
    sim, _ = (simulations or SimulationCache()).start(scenario, run.seed)
    record, fell = run_closed_loop(sim, make_policy(run.policy_name, run.policy_config), run.schedule, run.duration_s)
    return record.arrays(), fell


def run_experiment_batch(runs: list[ExperimentRun]) -> list[tuple[dict, bool]]:
    """The runs of one worker task, one result per run, on one reused simulation per scenario."""
    simulations = SimulationCache()
    return [run_experiment(run, simulations) for run in runs]

