"""Steady-state data for the MLP (Algorithm 1, line 1): constant-command episodes in simulation.

    python -m tools.collect_steady_state --episodes 1000 --seed 0 --out data/steady_state_1000.npz

Each episode draws a command from the paper's Gaussian (clipped to the supported range), stands
the robot up and holds the command for 10 s. Samples at 100 Hz keep the executed command, the
contact phases and the estimated [wz, vx, vy]; the first 2 s are marked as transient (the training
windows only use targets after them, histories may reach back). Falls are discarded and counted.
Episodes run in worker processes on every core; episode i's seed comes from (seed, i), so the data
do not depend on the number of workers, and `--grow` appends episodes to an existing file.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time

import numpy as np

from robot_sim.episodes import CommandDistribution
from robot_sim.recording import SignalLog, ticks_per_sample
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.datasets import load_dataset, progress_line, provenance, save_dataset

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


def run_episode(job: tuple[str | None, int, int, float]) -> tuple[int, dict | None]:
    """One episode in a worker: (index, arrays) or (index, None) after a fall."""
    scenario_path, seed, index, duration = job
    command, sim_seed = episode_seeds(seed, index)
    sim = build_simulation(load_scenario(scenario_path), sim_seed)
    sim.reset()
    every = ticks_per_sample(sim.control_dt, SAMPLE_HZ)
    log = SignalLog.empty()
    for tick in range(int(round(duration / sim.control_dt))):
        state = sim.step(command)
        if sim.fallen:
            return index, None
        if tick % every == 0:
            log.append(state)
    arrays = log.arrays()
    return index, {key: arrays[key] for key in ("time_s", "command", "contact_phase", "velocity")}


def collect(episodes: int, seed: int, first_index: int = 0, scenario: str | None = None,
            workers: int | None = None, duration_s: float = EPISODE_S, quiet: bool = False) -> dict:
    """Run episodes [first_index, first_index + episodes); return stacked arrays of the kept ones."""
    jobs = [(scenario, seed, i, duration_s) for i in range(first_index, first_index + episodes)]
    workers = workers or os.cpu_count() or 1
    results, falls, start = {}, [], time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        for done, (index, arrays) in enumerate(pool.imap_unordered(run_episode, jobs, chunksize=1), 1):
            if arrays is None:
                falls.append(index)
            else:
                results[index] = arrays
            if not quiet:
                print(progress_line(done, episodes, len(falls), time.perf_counter() - start), end="", flush=True,
                      file=sys.stderr)
    if not quiet:
        print(file=sys.stderr)
    kept = sorted(results)
    stack = {key: np.stack([results[i][key] for i in kept]) for key in ("command", "contact_phase", "velocity")}
    stack["time_s"] = results[kept[0]]["time_s"] if kept else np.zeros(0)
    stack["episode_index"] = np.array(kept, dtype=np.int64)
    stack["episode_command"] = np.array([episode_seeds(seed, i)[0] for i in kept]).reshape(-1, 3)
    return {"arrays": stack, "falls": sorted(falls), "wall_s": time.perf_counter() - start, "workers": workers}


def run(episodes: int, seed: int, out: str, grow: bool = False, scenario: str | None = None,
        workers: int | None = None, quiet: bool = False) -> dict:
    """Collect (or grow) a dataset file and return a summary."""
    existing = load_dataset(out) if grow and os.path.exists(out) else None
    first = 0
    if existing is not None:
        if existing.meta["seed"] != seed or existing.meta.get("scenario") != scenario:
            raise SystemExit(f"{out}: was collected with seed {existing.meta['seed']} and scenario "
                             f"{existing.meta.get('scenario')}; grow it with the same ones")
        first = int(existing.meta["episodes_attempted"])
    result = collect(episodes, seed, first, scenario, workers, quiet=quiet)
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
               "episodes_per_min": round(rate, 1), "workers": result["workers"]}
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
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    run(args.episodes, args.seed, args.out, args.grow, args.scenario, args.workers, args.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
