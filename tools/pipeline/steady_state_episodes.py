"""Steady-state episodes for the MLP: each episode's command and seed, one run of a worker task, the results stacked.

Each episode draws a command from the paper's Gaussian (``paper``, unclipped) or clips it to the
range the trot supports (``clipped``), stands the robot up and holds the command; samples at 100 Hz
keep the executed command, the contact phases and the estimated [wz, vx, vy], and a fall is kept as
its reason and time. Episode i's command and seed come from (seed, i), so the data do not depend on
the number of workers, the chunking or the batching. `collect` runs episodes on worker processes or
Ray; `tools.pipeline.steady_state_shards` writes them to resumable shards and
`tools.pipeline.collect_steady_state` is the command line.
"""

from __future__ import annotations

import itertools
import os
import sys
import time
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from robot_sim.episodes import CommandDistribution, run_episodes
from robot_sim.recording import SignalLog, ticks_per_sample
from robot_sim.scenario import load_scenario
from robot_sim.batch import SimulationCache, worker_cache
from tools.pipeline import parallel

EPISODE_S = 10.0
TRANSIENT_S = 2.0
SAMPLE_HZ = 100.0
DISTRIBUTIONS = {
    "paper": CommandDistribution(limit=None),  # the paper's Gaussian as drawn; falls are discarded
    "clipped": CommandDistribution(),  # clipped to the trot's supported range (the earlier default)
}
DEFAULT_DISTRIBUTION = "paper"
EPISODE_ARRAYS = ("command", "contact_phase", "velocity")


class EpisodeJob(NamedTuple):
    """One episode to run: scenario file (None: default), collection seed, episode index, length, distribution."""

    scenario: str | None
    seed: int
    index: int
    duration_s: float
    distribution: str = DEFAULT_DISTRIBUTION


def command_distribution(name: str) -> CommandDistribution:
    """The named command distribution, or ValueError listing the names there are."""
    if name not in DISTRIBUTIONS:
        raise ValueError(f"unknown command distribution {name!r}; choose one of {sorted(DISTRIBUTIONS)}")
    return DISTRIBUTIONS[name]


def episode_seeds(seed: int, index: int, distribution: str = DEFAULT_DISTRIBUTION) -> tuple[np.ndarray, int]:
    """The command and the simulation seed of episode ``index`` of a collection seeded ``seed``.

    Both distributions use the same draw, so a clipped episode is the clipped form of the paper's.
    """
    sequence = np.random.SeedSequence([seed, index])
    command = command_distribution(distribution).sample(np.random.default_rng(sequence))
    sim_seed = int(sequence.generate_state(1)[0])
    return command, sim_seed


def attempted_commands(seed: int, episodes: int, distribution: str) -> np.ndarray:
    """(episodes, 3): the command of every attempted episode [0, episodes), kept or fallen."""
    return np.array([episode_seeds(seed, i, distribution)[0] for i in range(episodes)]).reshape(-1, 3)


def is_fall(result: dict) -> bool:
    """Whether an episode result records a fall (and holds no arrays)."""
    return "fall_reason" in result


def run_episode(job: tuple, simulations: SimulationCache | None = None) -> dict:
    """One episode: its arrays, or {fall_reason, fall_time_s} after a fall (reusing ``simulations``)."""
    job = EpisodeJob(*job)
    command, sim_seed = episode_seeds(job.seed, job.index, job.distribution)
    sim, _ = (simulations or SimulationCache()).start(load_scenario(job.scenario), sim_seed)
    every = ticks_per_sample(sim.control_dt, SAMPLE_HZ)
    log = SignalLog.empty()
    for tick in range(int(round(job.duration_s / sim.control_dt))):
        state = sim.step(command)
        if sim.fallen:
            return {"fall_reason": str(sim.fall), "fall_time_s": round(float(state.time_s), 3)}
        if tick % every == 0:
            log.append(state)
    arrays = log.arrays()
    return {key: arrays[key] for key in ("time_s", *EPISODE_ARRAYS)}


def run_episodes_one_by_one(jobs: list[tuple]) -> list[dict]:
    """The episodes of one worker task, one result per job, one after another on a reused simulation (the oracle)."""
    simulations = SimulationCache()
    return [run_episode(job, simulations) for job in jobs]


def run_episode_batch(jobs: list[tuple]) -> list[dict]:
    """The episodes of one worker task, one result per job: consecutive jobs of one scenario and length
    run together on a batch of robots (`robot_sim.batched_simulation`), with the results of `run_episode`."""
    simulations, results = worker_cache(), []
    for group in _same_settings(jobs):
        group = [EpisodeJob(*job) for job in group]
        first = group[0]
        drawn = [episode_seeds(job.seed, job.index, job.distribution) for job in group]
        scenario = load_scenario(first.scenario)
        every = ticks_per_sample(scenario.control_dt_s, SAMPLE_HZ)
        records = run_episodes(scenario, [seed for _, seed in drawn], np.array([command for command, _ in drawn]),
                               first.duration_s, every, simulations, truth=False)
        results.extend(_episode_result(record) for record in records)
    return results


def _same_settings(jobs: list[tuple]) -> list[list[tuple]]:
    """Runs of consecutive jobs with the same scenario and episode length (each run is one batch)."""
    settings = lambda job: (EpisodeJob(*job).scenario, EpisodeJob(*job).duration_s)  # noqa: E731
    return [list(group) for _, group in itertools.groupby(jobs, settings)]


def _episode_result(record) -> dict:
    """The result dict of `run_episode` from an episode record."""
    if record.fall_reason is not None:
        return {"fall_reason": str(record.fall_reason), "fall_time_s": round(float(record.fall_time_s), 3)}
    return {"time_s": record.time_s, "command": record.command, "contact_phase": record.contact_phase,
            "velocity": record.estimated}


def stack_results(results: list[dict], first_index: int, seed: int, distribution: str) -> tuple[dict, dict]:
    """Arrays of the kept episodes of results for episodes first_index, ...; and the fall record."""
    kept = [first_index + i for i, result in enumerate(results) if not is_fall(result)]
    kept_arrays = [result for result in results if not is_fall(result)]
    stack = {key: np.stack([arrays[key] for arrays in kept_arrays]) if kept_arrays else np.zeros((0, 0, 0))
             for key in EPISODE_ARRAYS}
    stack["time_s"] = kept_arrays[0]["time_s"] if kept_arrays else np.zeros(0)
    stack["episode_index"] = np.array(kept, dtype=np.int64)
    stack["episode_command"] = np.array([episode_seeds(seed, i, distribution)[0] for i in kept]).reshape(-1, 3)
    falls = [(first_index + i, result) for i, result in enumerate(results) if is_fall(result)]
    record = {"fall_episodes": [index for index, _ in falls],
              "fall_reasons": [result["fall_reason"] for _, result in falls],
              "fall_times_s": [result["fall_time_s"] for _, result in falls]}
    return stack, record


class _Progress:
    """Moves the progress bar one episode per result and shows the falls so far."""

    def __init__(self, bar: tqdm):
        self.bar, self.falls = bar, 0

    def __call__(self, _index: int, result: dict) -> None:
        """One episode done."""
        self.falls += is_fall(result)
        self.bar.set_postfix(falls=self.falls, refresh=False)
        self.bar.update()


def collect(episodes: int, seed: int, first_index: int = 0, scenario: str | None = None,
            workers: int | None = None, duration_s: float = EPISODE_S, quiet: bool = False,
            ray_address: str | None = None, chunk_size: int | None = None,
            distribution: str = DEFAULT_DISTRIBUTION, on_result=None, batched: bool = True) -> dict:
    """Run episodes [first_index, first_index + episodes); return stacked arrays of the kept ones.

    ``on_result(index, result)`` is also called as each episode finishes (index counts from 0 here).
    Each worker task runs its episodes as one batch of robots, or with ``batched=False`` one by one
    (the single-robot path; the arrays are identical).
    """
    command_distribution(distribution)
    jobs = [EpisodeJob(scenario, seed, i, duration_s, distribution)
            for i in range(first_index, first_index + episodes)]
    start = time.perf_counter()
    with tqdm(total=episodes, unit="episode", file=sys.stderr, disable=quiet,
              desc=f"episodes {first_index}-{first_index + episodes}") as bar:
        progress = _Progress(bar)

        def report(index: int, result: dict) -> None:
            progress(index, result)
            if on_result is not None:
                on_result(index, result)

        run_batch = run_episode_batch if batched else run_episodes_one_by_one
        results = parallel.run_jobs(run_batch, jobs, workers, ray_address, chunk_size, report)
    stack, record = stack_results(results, first_index, seed, distribution)
    return {"arrays": stack, "falls": record["fall_episodes"], "fall_record": record,
            "wall_s": time.perf_counter() - start, "workers": workers or os.cpu_count() or 1, "ray": ray_address}
