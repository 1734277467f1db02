"""Log -> steady-state dataset (the MLP's training format), to check or finetune the MLP offline on recorded data.

    python -m tools.pipeline.log_to_steady_state LOG [LOG ...] --out data/robot_steady_state.npz \
        [--episode-s 10] [--transient-s 2] [--evaluate adapter/models/mlp_h10.npz]

An episode, as ``tools.pipeline.collect_steady_state`` makes them, is ``episode_s`` of one held
command sampled at 100 Hz: the executed command, the contact phases and the estimated
[omega_z, v_x, v_y], with the first ``transient_s`` marked as transient. Here each stretch of
the log's robot states with one operator command, no tape playing (command_total equal to
command_operator), STATUS_OK throughout and no state lost is cut into as many whole episodes as
fit, one after another from the stretch's start; the rest of a stretch is dropped. Record such
stretches with the ``passthrough`` adapter (or none) and a timeline of held commands. The file
loads with ``tools.pipeline.datasets.load_dataset`` and feeds ``tools.pipeline.train_steady_state``
(``--data``); ``--evaluate MLP`` prints that MLP's per-episode error on it, the paper's measure
(max over episodes of the mean absolute error), which says how far a model trained in simulation
is from this robot.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from tools.pipeline.datasets import load_dataset, provenance, save_dataset
from tools.pipeline.robot_log import RobotLog, read_robot_log

ROBOT_RATE_HZ = 500.0
SAMPLE_HZ = 100.0  # as collect_steady_state samples
EPISODE_S = 10.0
TRANSIENT_S = 2.0


def steady_stretches(robot: RobotLog) -> list[tuple[int, int]]:
    """[start, stop) rows of the log holding one command, no tape, STATUS_OK and consecutive sequence numbers."""
    good = robot.ok & np.all(robot.command_total == robot.command_operator, axis=1)
    starts = np.ones(len(robot), dtype=bool)
    starts[1:] = (np.any(robot.command_operator[1:] != robot.command_operator[:-1], axis=1)
                  | (np.diff(robot.sequence) != 1) | (np.diff(robot.run) != 0) | (good[1:] != good[:-1]))
    first = np.flatnonzero(starts)
    bounds = zip(first.tolist(), [*first[1:].tolist(), len(robot)])
    return [(start, stop) for start, stop in bounds if good[start]]


def episode_rows(stretches: list[tuple[int, int]], episode_s: float, stride: int) -> list[np.ndarray]:
    """Row indices of each whole episode (``episode_s`` at one sample every ``stride`` states) of each stretch."""
    states = round(episode_s * ROBOT_RATE_HZ)
    episodes = []
    for start, stop in stretches:
        for first in range(start, stop - states + 1, states):
            episodes.append(np.arange(first, first + states, stride))
    return episodes


def convert(robot: RobotLog, episode_s: float = EPISODE_S, sample_hz: float = SAMPLE_HZ) -> dict[str, np.ndarray]:
    """The dataset arrays of a log: (E, T, .) command, contact_phase, velocity; time_s; episode ids and commands."""
    stride = round(ROBOT_RATE_HZ / sample_hz)
    if abs(ROBOT_RATE_HZ / sample_hz - stride) > 1e-9:
        raise ValueError(f"sample_hz {sample_hz} does not divide the robot's {ROBOT_RATE_HZ:g} Hz")
    episodes = episode_rows(steady_stretches(robot), episode_s, stride)
    if not episodes:
        raise ValueError(f"no stretch of {episode_s:g} s with one held command, no tape and STATUS_OK in the log; "
                         "record held commands with the passthrough adapter")
    rows = np.stack(episodes)
    return {"command": robot.command_total[rows], "contact_phase": robot.contact_phase[rows],
            "velocity": robot.velocity[rows], "time_s": np.arange(rows.shape[1]) / sample_hz,
            "episode_index": np.arange(len(episodes), dtype=np.int64),
            "episode_command": robot.command_operator[rows[:, 0]],
            "attempted_command": robot.command_operator[rows[:, 0]]}


def evaluate(path: str, mlp: str) -> dict:
    """The MLP's per-episode mean absolute error on a dataset file (the paper's test measure)."""
    from adapter.mlp_windows import episode_windows
    from adapter.steady_state_mlp import load_mlp
    from adapter.train_mlp import episode_mae_report

    dataset, (model, _) = load_dataset(path), load_mlp(mlp)
    arrays = dataset.arrays
    observations, targets, ids = episode_windows(arrays["command"], arrays["contact_phase"], arrays["velocity"],
                                                 arrays["time_s"], model.config.history_steps,
                                                 float(dataset.meta["transient_s"]))
    report = episode_mae_report(model, observations.astype(np.float32), targets, ids)
    per_episode = report.episode_mae.mean(axis=1)
    return {"mlp": mlp, "episodes": int(per_episode.size), "max_episode_mae": report.max_episode_mae,
            "mean_episode_mae": float(per_episode.mean()),
            "max_episode_mae_per_component": report.max_episode_mae_per_component.tolist()}


def run(*, logs: list[str], out: str, episode_s: float = EPISODE_S, transient_s: float = TRANSIENT_S,
        evaluate_mlp: str | None = None) -> dict:
    """Convert the logs into one dataset file; returns its provenance record (and the evaluation)."""
    parts = [convert(read_robot_log(path), episode_s) for path in logs]
    arrays = {key: np.concatenate([part[key] for part in parts]) for key in parts[0] if key != "time_s"}
    arrays["time_s"] = parts[0]["time_s"]
    arrays["episode_index"] = np.arange(len(arrays["episode_index"]), dtype=np.int64)
    count = int(arrays["episode_index"].size)
    meta = provenance(kind="steady_state_from_log", logs=[str(path) for path in logs], seed=None,
                      episodes_attempted=count, episodes_kept=count, falls=0, fall_episodes=[], fall_reasons=[],
                      fall_times_s=[], episode_s=episode_s, transient_s=transient_s, sample_hz=SAMPLE_HZ)
    save_dataset(out, arrays, meta)
    print(f"log_to_steady_state: {count} episodes of {episode_s:g} s at {SAMPLE_HZ:g} Hz -> {out}")
    if evaluate_mlp is not None:
        meta["evaluation"] = evaluate(out, evaluate_mlp)
        print(json.dumps(meta["evaluation"]))
    return meta


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and convert."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", help="lcm-logger logs holding adapter_state")
    parser.add_argument("--out", required=True, help="dataset NPZ to write")
    parser.add_argument("--episode-s", type=float, default=EPISODE_S, help="seconds per episode")
    parser.add_argument("--transient-s", type=float, default=TRANSIENT_S, help="start of each episode not used as a target")
    parser.add_argument("--evaluate", default=None, metavar="MLP", help="print this MLP's per-episode error on the data")
    args = parser.parse_args(argv)
    try:
        run(logs=args.logs, out=args.out, episode_s=args.episode_s, transient_s=args.transient_s,
            evaluate_mlp=args.evaluate)
    except ValueError as error:
        print(f"log_to_steady_state: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
