"""One suite run per (split, case, policy, seed), scored from its 50 Hz record; run in worker processes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adapter.policy import StatusFlag
from robot_sim.batch import SimulationCache
from tools.paper.disturbance_suite.cases import Case, scenario_overrides
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment
from tools.pipeline.impulse_protocol import trot_period_s

GUARD_OFF = {"harm_guard": {"enabled": False}}
# Column of the suite -> (registered policy, policy config): the framework with its guard on and off.
POLICIES = {"passthrough": ("passthrough", None), "mpc": ("mpc", None), "mpc_unguarded": ("mpc", GUARD_OFF),
            "mpc+finetune": ("mpc+finetune", None), "mpc+finetune_unguarded": ("mpc+finetune", GUARD_OFF)}
GUARDED = ("mpc", "mpc+finetune")  # the defaults a user gets; each has an unguarded twin
AXES = ("wz", "vx", "vy")
RECORD_RATE_HZ = 50  # the in-process record: one row per adapter tick


@dataclass(frozen=True)
class SuiteJob:
    """Everything one worker needs for one run (picklable)."""

    split: str
    case: Case
    policy: str  # a key of POLICIES
    seed: int
    command: tuple[float, float, float]
    duration_s: float
    startup_s: float


def score(arrays: dict, axis: str, startup_s: float) -> dict:
    """Mean |true - commanded| along ``axis`` and planar, and the guard's engaged fraction, after start-up."""
    scored = arrays["time_s"] >= startup_s
    if not scored.any():
        return {"error_axis": None, "error_planar": None, "error_stride": None, "engaged_fraction": None}
    error = {a: arrays[f"true_{a}"][scored] - arrays[f"u_{a}"][scored] for a in AXES}
    disengaged = (arrays["flags"][scored].astype(int) & int(StatusFlag.GUARD_DISENGAGED)) != 0
    return {"error_axis": float(np.mean(np.abs(error[axis]))),
            "error_planar": float(np.mean(np.hypot(error["vx"], error["vy"]))),
            "error_stride": stride_planar_error(error["vx"], error["vy"]),
            "engaged_fraction": float(1.0 - disengaged.mean())}


def stride_planar_error(error_vx: np.ndarray, error_vy: np.ndarray, period_s: float | None = None) -> float | None:
    """Mean planar error of the velocity averaged over each gait cycle (a moving mean one trot period long).

    The second measure, beside the planar error of the 50 Hz samples: a trot sways the trunk in every
    cycle whatever the command, and no velocity offset can remove that sway, so the sample measure has a
    floor. Averaging over one cycle removes the periodic part (the paper's "natural response" once its
    periodic component is removed) and keeps what adaptation can change.
    """
    samples = int(round((period_s or trot_period_s()) * RECORD_RATE_HZ))
    if len(error_vx) < samples:
        return None
    window = np.full(samples, 1.0 / samples)
    mean_vx, mean_vy = np.convolve(error_vx, window, "valid"), np.convolve(error_vy, window, "valid")
    return float(np.mean(np.hypot(mean_vx, mean_vy)))


def run_one(job: SuiteJob, simulations: SimulationCache | None = None) -> dict:
    """One run: falls, fall time, errors and engagement (errors of a fallen run are not scored)."""
    name, config = POLICIES[job.policy]
    experiment = ExperimentRun(name, constant_command(job.command), job.duration_s, job.seed,
                               scenario_overrides=scenario_overrides(job.case, job.seed), policy_config=config)
    arrays, fell = run_experiment(experiment, simulations)
    scores = score(arrays, job.case.axis, job.startup_s)
    if fell:
        scores = {**scores, "error_axis": None, "error_planar": None, "error_stride": None}
    fall_time = float(arrays["time_s"][-1]) if fell and len(arrays["time_s"]) else None
    return {"split": job.split, "case": job.case.name, "family": job.case.family, "point": job.case.point,
            "axis": job.case.axis, "policy": job.policy, "seed": job.seed, "fell": bool(fell),
            "fall_time_s": fall_time, **scores}


def run_batch(jobs: list[SuiteJob]) -> list[dict]:
    """The runs of one worker task, on one reused simulation per scenario."""
    simulations = SimulationCache()
    return [run_one(job, simulations) for job in jobs]
