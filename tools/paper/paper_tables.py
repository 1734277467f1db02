"""The paper's Tables 1 and 2: max per-episode test MAE of the steady-state MLP, over training seeds.

    python -m tools.paper.paper_tables                # collects what is missing (resumable), then both tables
    python -m tools.paper.paper_tables --quick        # only data already on disk; rows without data are marked missing

Table 1 varies the number of training episodes (100, 1,000, 12,000: the first N attempted episodes
of one collection), Table 2 the history length H (1, 10, 20) at 12,000 episodes, as in the paper.
Commands come from the paper's unclipped Gaussian with falls discarded (`--distribution paper`);
`--distribution clipped` rebuilds the tables on the earlier clipped commands and labels them so.
Every row is trained with three seeds and evaluated on the same held-out episodes (another
collection seed, same distribution, falls discarded by the same rule); per row it reports the
paper's figure (the max over test episodes of the per-episode MAE, mean of [wz, vx, vy]) as the
mean over seeds, the 95th percentile and the median, the spread over seeds, the episodes that set
the max with their commands, and the fall rate of the training episodes.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np
import torch
from tqdm import tqdm

from adapter.mlp_windows import episode_windows
from adapter.steady_state_mlp import MlpConfig, load_mlp
from adapter.train_mlp import LazyWindows, TrainConfig, episode_mae_report, train_steady_state_mlp
from tools.pipeline import collect_steady_state, fall_regions, provenance, steady_state_shards
from tools.pipeline.datasets import load_dataset
from tools.paper.table_rows import build_tables, missing_row, reached_command, row_from_seeds

PAPER_TABLE1 = {"100": 0.1301, "1000": 0.0429, "12000": 0.0211}
PAPER_TABLE2 = {"1": 0.0308, "10": 0.0211, "20": 0.0267}  # the paper's Table 2 uses its 12,000 episodes
TABLE1_EPISODES = (100, 1000, 12000)
TABLE2_HISTORY = (1, 10, 20)
TABLE2_EPISODES = 12000
TABLE1_HISTORY = 10
SEEDS = (0, 1, 2)
TEST_EPISODES = 100
SHIPPED_MLP = "adapter/models/mlp_h10.npz"  # the adapter's model, evaluated on the same held-out episodes
DATA = {  # (training file, held-out test file) per distribution
    "paper": ("data/steady_state_paper_train.npz", "data/steady_state_paper_test.npz"),
    "clipped": ("data/steady_state_train.npz", "data/steady_state_test.npz"),
}


def _in_file(path: str, seed: int, distribution: str) -> int:
    """Episodes attempted in the dataset file (0 if absent or made with another seed or distribution)."""
    if not pathlib.Path(path).is_file():
        return 0
    meta = load_dataset(path).meta
    same = (meta["seed"], meta.get("distribution", "clipped")) == (seed, distribution)
    return int(meta["episodes_attempted"]) if same else 0


def prepare(path: str, episodes: int, seed: int, distribution: str, collect: bool) -> int:
    """Make ``path`` hold the first ``episodes`` episodes (collecting when allowed); return how many it holds."""
    in_file = _in_file(path, seed, distribution)
    if in_file >= episodes:
        return episodes
    if collect:
        collect_steady_state.run(episodes, seed, path, distribution=distribution)  # resumes from the shards
        return episodes
    in_shards = steady_state_shards.shards_available(path, seed, None, distribution)
    if in_shards > in_file:  # shards of a run still going or stopped: use the prefix they cover
        steady_state_shards.merge(path, min(in_shards, episodes), seed, distribution=distribution)
    return min(_in_file(path, seed, distribution), episodes)


def windows(path: str, history_steps: int, episodes: int | None = None, lazy: bool = False):
    """(observations, targets, episode ids) of the first ``episodes`` attempted episodes; lazy rows if asked."""
    data = load_dataset(path)
    arrays = data.arrays
    keep = np.ones(arrays["episode_index"].shape, bool) if episodes is None else arrays["episode_index"] < episodes
    command, contact, velocity = arrays["command"][keep], arrays["contact_phase"][keep], arrays["velocity"][keep]
    if not lazy:
        return episode_windows(command, contact, velocity, arrays["time_s"], history_steps,
                               float(data.meta["transient_s"]))
    first = max(int(np.searchsorted(arrays["time_s"], float(data.meta["transient_s"]) - 1e-9)), history_steps)
    rows = LazyWindows(command, contact, first, history_steps)
    targets = velocity[:, first:].reshape(-1, velocity.shape[2]).astype(np.float64)
    return rows, targets, np.repeat(np.arange(command.shape[0]), rows.per_episode)


def train_seed(data: str, test_windows, history: int, episodes: int, iterations: int, seed: int) -> dict:
    """Train one model on the first ``episodes`` episodes; its per-episode held-out MAE and training figures."""
    torch.set_num_threads(1)
    observations, targets, episode_id = windows(data, history, episodes, lazy=True)
    result = train_steady_state_mlp(observations, targets, episode_id, MlpConfig(history_steps=history),
                                    TrainConfig(iterations=iterations, seed=seed))
    test_obs, test_targets, test_ids = test_windows
    report = episode_mae_report(result.model, test_obs.astype(np.float32), test_targets, test_ids)
    return {"seed": seed, "episode_mae": report.episode_mae, "parameters": result.model.num_parameters(),
            "internal_split_max": result.test_report.max_episode_mae, "best_iteration": result.best_iteration}


def reached_episodes(path: str) -> np.ndarray:
    """Per held-out episode (kept ones, in file order): whether the robot reached its command within 10 %."""
    data = load_dataset(path)
    after = data.arrays["time_s"] >= float(data.meta["transient_s"])
    mean_velocity = data.arrays["velocity"][:, after].astype(np.float64).mean(axis=1)
    return reached_command(mean_velocity, data.arrays["episode_command"].astype(np.float64))


def steady_state_spread(path: str, episode: int) -> dict:
    """How settled one episode is after the transient: velocity sd and the mean tracking error, per axis."""
    data = load_dataset(path)
    position = int(np.flatnonzero(data.arrays["episode_index"] == episode)[0])
    after = data.arrays["time_s"] >= float(data.meta["transient_s"])
    velocity = data.arrays["velocity"][position, after].astype(np.float64)
    command = data.arrays["command"][position, after].astype(np.float64)
    return {"velocity_sd": dict(zip(("wz", "vx", "vy"), map(float, velocity.std(axis=0)))),
            "mean_tracking_error": dict(zip(("wz", "vx", "vy"), map(float, (velocity - command).mean(axis=0))))}


def _median_velocity_sd(path: str) -> dict:
    """Median over a dataset's episodes of the post-transient velocity sd, per axis (a typical episode)."""
    data = load_dataset(path)
    after = data.arrays["time_s"] >= float(data.meta["transient_s"])
    spread = np.median(data.arrays["velocity"][:, after].astype(np.float64).std(axis=1), axis=0)
    return dict(zip(("wz", "vx", "vy"), map(float, spread)))


def shipped_model_on_test(test: str, model_path: str = SHIPPED_MLP) -> dict:
    """The shipped MLP's max, p95 and median per-episode MAE on the held-out episodes, and its worst command."""
    model, meta = load_mlp(model_path)
    test_obs, test_targets, test_ids = windows(test, model.config.history_steps)
    per_episode = episode_mae_report(model, test_obs.astype(np.float32), test_targets, test_ids).episode_mae.mean(1)
    commands = load_dataset(test).arrays["episode_command"]
    inside = np.all(np.abs(commands) <= fall_regions.CLIP_BOX, axis=1)  # the range it was trained on, if clipped
    return {"model": model_path, "trained_on": meta.get("data"), "max": float(per_episode.max()),
            "p95": float(np.percentile(per_episode, 95)), "median": float(np.median(per_episode)),
            "worst_command": [float(v) for v in commands[int(np.argmax(per_episode))]],
            **{f"{name}_clip_box": {"episodes": int(mask.sum()), "max": float(per_episode[mask].max()),
                                    "median": float(np.median(per_episode[mask]))}
               for name, mask in (("inside", inside), ("outside", ~inside)) if mask.any()}}


def fall_rate(path: str, episodes: int) -> float:
    """Share of the first ``episodes`` attempted episodes of a dataset that fell."""
    falls = load_dataset(path).meta["fall_episodes"]
    return sum(index < episodes for index in falls) / episodes


def _row(data: str, test: str, test_windows, history: int, episodes: int, available: int, iterations: int,
         seeds: tuple[int, ...], paper: float, resume: str) -> dict:
    """One table row over seeds, or a row marked missing when the data do not reach ``episodes``."""
    if available < episodes:
        return missing_row(paper, f"{available} of {episodes} training episodes collected; resume: {resume}")
    per_seed = [train_seed(data, test_windows, history, episodes, iterations, seed)
                for seed in tqdm(seeds, desc=f"H={history} episodes={episodes}", unit="seed", file=sys.stderr)]
    test_data = load_dataset(test).arrays
    row = row_from_seeds(per_seed, test_data["episode_command"], test_data["episode_index"], paper,
                         fall_rate(data, episodes), reached_episodes(test))
    for worst in row["worst_episodes"]:
        worst.update(steady_state_spread(test, worst["test_episode"]))
    print(f"H={history:2d} episodes={episodes:5d}: max held-out episode MAE {row['ours']:.4f} "
          f"(sd {row['seeds']['max']['std']:.4f} over {len(seeds)} seeds; paper {paper})", flush=True)
    return {**row, "train_episodes_attempted": episodes, "history_steps": history}


def run(distribution: str = "paper", quick: bool = False, iterations: int = 15_000, seeds=SEEDS,
        out: str = "results/tables.json", data: str | None = None, test: str | None = None,
        test_episodes: int = TEST_EPISODES) -> dict:
    """Build both tables (collecting first unless ``quick``) and write them with their claims."""
    data, test = data or DATA[distribution][0], test or DATA[distribution][1]
    block = provenance.record(seeds=list(seeds), models=[SHIPPED_MLP])  # its own MLPs are trained, not loaded
    resume = f"python -m tools.pipeline.collect_steady_state --episodes {TABLE2_EPISODES} --seed 0 --out {data} " \
             f"--distribution {distribution}"
    available = prepare(data, max(TABLE1_EPISODES), 0, distribution, collect=not quick)
    test_available = prepare(test, test_episodes, 1, distribution, collect=not quick)
    if test_available < test_episodes:
        raise SystemExit(f"{test}: {test_available} of {test_episodes} held-out episodes on disk; collect them: "
                         f"python -m tools.pipeline.collect_steady_state --episodes {test_episodes} --seed 1 --out {test} "
                         f"--distribution {distribution}")
    rows = {}
    for history in sorted(set(TABLE2_HISTORY) | {TABLE1_HISTORY}):
        test_windows = windows(test, history)
        sizes = TABLE1_EPISODES if history == TABLE1_HISTORY else (TABLE2_EPISODES,)
        for episodes in sizes:
            paper = PAPER_TABLE1[str(episodes)] if history == TABLE1_HISTORY else PAPER_TABLE2[str(history)]
            rows[(history, episodes)] = _row(data, test, test_windows, history, episodes, available, iterations,
                                             tuple(seeds), paper, resume)
    table1 = {str(n): rows[(TABLE1_HISTORY, n)] for n in TABLE1_EPISODES}
    table2 = {str(h): {**rows[(h, TABLE2_EPISODES)], "paper": PAPER_TABLE2[str(h)]} for h in TABLE2_HISTORY}
    test_meta, data_meta = load_dataset(test).meta, load_dataset(data).meta
    regions = fall_regions.from_dataset(data)
    metadata = {
        "metric": "max over held-out test episodes of the per-episode MAE, mean over [wz, vx, vy]; "
                  "`ours` is its mean over training seeds",
        "distribution": distribution, "command_distribution": data_meta["command_distribution"],
        "label": "" if distribution == "paper" else "CLIPPED commands, not the paper's distribution",
        "train_data": data, "train_episodes_available": available, "test_data": test,
        "test_episodes_attempted": test_meta["episodes_attempted"], "test_episodes": test_meta["episodes_kept"],
        "test_fall_rate": test_meta["fall_rate"], "test_velocity_sd_median": _median_velocity_sd(test),
        "iterations": iterations, "seeds": list(seeds),
        "table2_train_episodes": TABLE2_EPISODES, "quick": quick,
    }
    result = build_tables(table1, table2, metadata, regions)
    result["shipped_model_on_test"] = shipped_model_on_test(test)
    block["data"] = provenance.file_hashes([data, test])
    provenance.write_json(result, out, block=block)
    fall_regions.plot(regions, str(pathlib.Path(out).with_name("tables_falls.png")), distribution)
    print(f"wrote {out}")
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distribution", choices=sorted(DATA), default="paper")
    parser.add_argument("--quick", action="store_true", help="use the data on disk only; never collect")
    parser.add_argument("--iterations", type=int, default=15_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--data", default=None, help="training dataset (default: by distribution)")
    parser.add_argument("--test-data", default=None, help="held-out dataset (default: by distribution)")
    parser.add_argument("--test-episodes", type=int, default=TEST_EPISODES, help="held-out episodes attempted")
    parser.add_argument("--out", default="results/tables.json")
    args = parser.parse_args(argv)
    run(args.distribution, args.quick, args.iterations, tuple(args.seeds), args.out, args.data, args.test_data,
        args.test_episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
