"""Steady-state data for the MLP (Algorithm 1, line 1): constant-command episodes in simulation.

    python -m tools.collect_steady_state --episodes 1000 --seed 0 --out data/steady_state_1000.npz

Each episode draws a command from the paper's Gaussian (clipped to the supported range), stands
the robot up and holds the command for 10 s. Samples at 100 Hz keep the executed command, the
contact phases and the estimated [wz, vx, vy]; the first 2 s are marked as transient (the training
windows only use targets after them, histories may reach back). Falls are discarded and counted.
Episodes run in chunks in worker processes on every core, or on a Ray cluster with `--ray ADDRESS`
(`--ray local` starts one here); episode i's seed comes from (seed, i), so the data do not depend
on the number of workers, the chunking or the backend, and `--grow` appends episodes to an
existing file.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from robot_sim.episodes import CommandDistribution
from robot_sim.recording import SignalLog, ticks_per_sample
from robot_sim.scenario import load_scenario
from robot_sim.batch import SimulationCache
from tools import parallel
from tools.datasets import load_dataset, provenance, save_dataset

EPISODE_S = 10.0
TRANSIENT_S = 2.0
SAMPLE_HZ = 100.0


def episode_seeds(seed: int, index: int) -> tuple[np.ndarray, int]:
    """The command and the simulation seed of episode ``index`` of a collection seeded ``seed``."""
    sequence = np.random.SeedSequence([seed, index])
    command_rng = np.random.default_rng(sequence)
    command = CommandDistribution().sample(command_rng)
    sim_seed = int(sequence.generate_state(1)[0])
    return command, sim_seed


def run_episode(job: tuple[str | None, int, int, float], simulations: SimulationCache | None = None) -> dict | None:
    """One episode: its arrays, or None after a fall (on a simulation of ``simulations`` when given)."""
    scenario_path, seed, index, duration = job
    command, sim_seed = episode_seeds(seed, index)
    sim, _ = (simulations or SimulationCache()).start(load_scenario(scenario_path), sim_seed)
    every = ticks_per_sample(sim.control_dt, SAMPLE_HZ)
    log = SignalLog.empty()
    for tick in range(int(round(duration / sim.control_dt))):
        state = sim.step(command)
        if sim.fallen:
            return None
        if tick % every == 0:
            log.append(state)
    arrays = log.arrays()
    return {key: arrays[key] for key in ("time_s", "command", "contact_phase", "velocity")}


def run_episode_batch(jobs: list[tuple[str | None, int, int, float]]) -> list[dict | None]:
    """The episodes of one worker task, one result per job, on one reused simulation per scenario."""
    simulations = SimulationCache()
    return [run_episode(job, simulations) for job in jobs]


class _Progress:
    """Moves the progress bar one episode per result and shows the falls so far."""

    def __init__(self, bar: tqdm):
        self.bar, self.falls = bar, 0

    def __call__(self, _index: int, arrays: dict | None) -> None:
        """One episode done."""
        self.falls += arrays is None
        self.bar.set_postfix(falls=self.falls, refresh=False)
        self.bar.update()


def collect(episodes: int, seed: int, first_index: int = 0, scenario: str | None = None,
            workers: int | None = None, duration_s: float = EPISODE_S, quiet: bool = False,
            ray_address: str | None = None, chunk_size: int | None = None) -> dict:
    """Run episodes [first_index, first_index + episodes); return stacked arrays of the kept ones."""
    jobs = [(scenario, seed, i, duration_s) for i in range(first_index, first_index + episodes)]
    start = time.perf_counter()
    with tqdm(total=episodes, unit="episode", file=sys.stderr, disable=quiet) as bar:
        results = parallel.run_jobs(run_episode_batch, jobs, workers, ray_address, chunk_size, _Progress(bar))
    kept = [first_index + i for i, arrays in enumerate(results) if arrays is not None]
    falls = [first_index + i for i, arrays in enumerate(results) if arrays is None]
    kept_arrays = [arrays for arrays in results if arrays is not None]
    stack = {key: np.stack([arrays[key] for arrays in kept_arrays]) for key in ("command", "contact_phase", "velocity")}
    stack["time_s"] = kept_arrays[0]["time_s"] if kept_arrays else np.zeros(0)
    stack["episode_index"] = np.array(kept, dtype=np.int64)
    stack["episode_command"] = np.array([episode_seeds(seed, i)[0] for i in kept]).reshape(-1, 3)
    return {"arrays": stack, "falls": sorted(falls), "wall_s": time.perf_counter() - start,
            "workers": workers or os.cpu_count() or 1, "ray": ray_address}


def run(episodes: int, seed: int, out: str, grow: bool = False, scenario: str | None = None,
        workers: int | None = None, quiet: bool = False, ray_address: str | None = None,
        chunk_size: int | None = None) -> dict:
    """Collect (or grow) a dataset file and return a summary."""
    existing = load_dataset(out) if grow and os.path.exists(out) else None
    first = 0
    if existing is not None:
        if existing.meta["seed"] != seed or existing.meta.get("scenario") != scenario:
            raise SystemExit(f"{out}: was collected with seed {existing.meta['seed']} and scenario "
                             f"{existing.meta.get('scenario')}; grow it with the same ones")
        first = int(existing.meta["episodes_attempted"])
    result = collect(episodes, seed, first, scenario, workers, quiet=quiet, ray_address=ray_address,
                     chunk_size=chunk_size)
    arrays, falls = result["arrays"], result["falls"]
    if existing is not None:
        arrays = {key: np.concatenate([existing.arrays[key], value]) if key != "time_s" else value
                  for key, value in arrays.items()}
        falls = list(existing.meta["fall_episodes"]) + falls
    meta = provenance(
        kind="steady_state", seed=seed, scenario=scenario, episodes_attempted=first + episodes,
        episodes_kept=int(arrays["episode_index"].size), falls=len(falls), fall_episodes=falls,
        episode_s=EPISODE_S, transient_s=TRANSIENT_S, sample_hz=SAMPLE_HZ,
        command_distribution=CommandDistribution().__dict__,
    )
    save_dataset(out, arrays, meta)
    rate = episodes / result["wall_s"] * 60.0
    summary = {"out": out, "episodes_kept": meta["episodes_kept"], "falls": len(falls),
               "episodes_per_min": round(rate, 1), "workers": result["workers"], "ray": ray_address}
    if not quiet:
        print(summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="data/steady_state.npz")
    parser.add_argument("--grow", action="store_true", help="append new episodes to an existing file")
    parser.add_argument("--scenario", default=None)
    parallel.add_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    args = parser.parse_args(argv)
    run(args.episodes, args.seed, args.out, args.grow, args.scenario, args.workers, args.quiet, args.ray,
        args.chunk_size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
