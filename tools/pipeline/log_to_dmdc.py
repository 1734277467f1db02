"""Log -> DMDc dataset and fit (Algorithm 1, lines 3-4, on recorded data): e and du at 50 Hz, then A, B.

    python -m tools.pipeline.log_to_dmdc LOG [LOG ...] --out data/dmdc_robot_data.npz \
        [--mlp adapter/models/mlp_h10.npz] [--model-out data/dmdc_robot.npz] [--metrics data/dmdc_robot.json]

For a log of kicked runs (``tools.pipeline.kick_tapes`` over the wire, base commands from the
operator), the adapter's own offline replay (``adapter.offline``) runs the MLP alone over the
log's states, so e = v_ss - v at each answered state is what the adapter computes live; du is
that state's command_total - command_operator, the offset the robot executed. The answered states
are cut into segments at every change of the operator command, every state that is not STATUS_OK
and every lost answer, and each segment's first ``fit_dmdc.SETTLE_S`` is dropped, as the
in-process collection drops the start of each interval. The dataset (``tools.pipeline.datasets``
format) keeps the 50 Hz rows; ``--model-out`` fits A, B with ``fit_dmdc.fit`` (the in-process fit's
code) and saves them as an adapter model with their metrics.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from adapter.adapter_loop import AdapterLoopConfig
from adapter.dmdc import save_dmdc
from adapter.framework_policy import FrameworkConfig, FrameworkPolicy
from adapter.offline import answer_arrays, replay
from tools.pipeline.datasets import provenance, save_dataset
from tools.pipeline.fit_dmdc import SETTLE_S, fit
from tools.pipeline.robot_log import read_robot_log

STATES_PER_ANSWER = 10  # 500 Hz states, one answered each 20 ms
US_PER_S = 1e6
FIELDS = ("time_s", "sequence", "error", "delta_u", "command", "ok")


def log_ticks(log_path: str | pathlib.Path, mlp_path: str, log=print) -> dict[str, np.ndarray]:
    """One row per answered state of a log: robot time, sequence, e (the MLP's), du, u and whether it was OK."""
    policy = FrameworkPolicy(FrameworkConfig(mlp_model=mlp_path, use_mpc=False))
    answers = answer_arrays(replay(log_path, policy, AdapterLoopConfig(), log=log))
    robot = read_robot_log(log_path)
    rows, cursor = [], 0
    for sequence in answers["answers_sequence"]:  # both in the robot's order, runs one after another
        cursor = cursor + int(np.flatnonzero(robot.sequence[cursor:] == sequence)[0])
        rows.append(cursor)
    rows = np.array(rows, dtype=np.int64)
    return {"time_s": robot.time_s[rows], "sequence": robot.sequence[rows], "error": answers["error"],
            "delta_u": robot.delta_u[rows], "command": robot.command_operator[rows], "ok": robot.ok[rows]}


def segments_from_ticks(ticks: dict[str, np.ndarray], first_index: int = 0) -> list[dict]:
    """Runs of answered states with one operator command, all OK and none lost, as ``fit_dmdc.fit`` takes them."""
    breaks = ~ticks["ok"]
    starts = np.ones(len(breaks), dtype=bool)
    starts[1:] = (np.any(ticks["command"][1:] != ticks["command"][:-1], axis=1)
                  | (np.diff(ticks["sequence"]) != STATES_PER_ANSWER) | breaks[1:] | breaks[:-1])
    segments, index = [], first_index
    for start, stop in _bounds(starts):
        keep = np.arange(start, stop)[~breaks[start:stop]]
        if keep.size < 2:
            continue
        time_us = np.round(ticks["time_s"][keep] * US_PER_S)  # robot clocks tick in whole microseconds
        segments.append({"index": index, "time_s": (time_us - time_us[0]) / US_PER_S, "error": ticks["error"][keep],
                         "delta_u": ticks["delta_u"][keep], "command": ticks["command"][keep[0]]})
        index += 1
    return segments


def _bounds(starts: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run beginning where ``starts`` is true."""
    first = np.flatnonzero(starts)
    return list(zip(first.tolist(), [*first[1:].tolist(), len(starts)]))


def dataset_arrays(segments: list[dict]) -> dict[str, np.ndarray]:
    """The segments as flat 50 Hz arrays with a segment id (the dataset file's layout)."""
    return {"segment": np.concatenate([np.full(len(s["time_s"]), s["index"]) for s in segments]),
            "time_s": np.concatenate([s["time_s"] for s in segments]),
            "error": np.concatenate([s["error"] for s in segments]),
            "delta_u": np.concatenate([s["delta_u"] for s in segments]),
            "command": np.concatenate([np.tile(s["command"], (len(s["time_s"]), 1)) for s in segments])}


def run(*, logs: list[str], out: str, mlp: str = FrameworkConfig.mlp_model, model_out: str | None = None,
        metrics_out: str | None = None) -> dict:
    """Convert the logs, save the dataset, and (with ``model_out``) fit and save A, B; returns the metrics."""
    segments = []
    for log_path in logs:
        segments += segments_from_ticks(log_ticks(log_path, mlp, log=lambda line: print(f"log_to_dmdc: {line}")),
                                        len(segments))
    if not segments:
        raise SystemExit("log_to_dmdc: no segment of OK states with one operator command in the logs")
    kept = sum(int((s["time_s"] >= SETTLE_S).sum()) for s in segments)
    meta = provenance(kind="dmdc_from_log", logs=[str(path) for path in logs], mlp=mlp, settle_s=SETTLE_S,
                      segments=len(segments), rows=int(sum(len(s["time_s"]) for s in segments)), rows_fitted=kept)
    save_dataset(out, dataset_arrays(segments), meta)
    print(f"log_to_dmdc: {len(segments)} segments, {meta['rows']} rows at 50 Hz ({kept} after each segment's "
          f"first {SETTLE_S:g} s) -> {out}")
    if model_out is None:
        return {}
    model, metrics, _ = fit(segments)
    save_dmdc(model_out, model.__class__(model.A, model.B, model.gram, {**model.metadata, "made_by":
                                                                        "python -m tools.pipeline.log_to_dmdc",
                                                                        "data": out, "metrics": metrics}))
    if metrics_out:
        pathlib.Path(metrics_out).write_text(json.dumps(metrics, indent=2) + "\n")
    print(json.dumps({key: metrics[key] for key in ("transitions", "one_step_rmse", "error_rms",
                                                     "persistence_rmse", "spectral_radius_A")}))
    return metrics


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and convert."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", help="lcm-logger logs holding adapter_state")
    parser.add_argument("--out", required=True, help="dataset NPZ to write")
    parser.add_argument("--mlp", default=FrameworkConfig.mlp_model, help="steady-state MLP giving e = v_ss - v")
    parser.add_argument("--model-out", default=None, help="also fit A, B and save them here (an adapter dmdc model)")
    parser.add_argument("--metrics", default=None, help="the fit's metrics as JSON (with --model-out)")
    args = parser.parse_args(argv)
    try:
        run(logs=args.logs, out=args.out, mlp=args.mlp, model_out=args.model_out, metrics_out=args.metrics)
    except ValueError as error:
        print(f"log_to_dmdc: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
