"""Robustness sweep: the Figure 6 forward trot with the framework through the link emulator, loss x delay.

    python -m tools.faults.link_sweep [--losses 0 5 10 20 40] [--delays 0 20 40 80] [--mode realtime] \
        [--duration 24] [--policy mpc] [--out results/link_sweep.json] [--png results/link_sweep.png]

Each cell is one ``tools.operate.launch`` run (robot, adapter, timeline and ``tools.operate.link_emulator``) with
``loss`` percent of the messages dropped in both directions and ``delay`` ms added to every
message from the adapter to the robot (so the round trip grows by ``delay``). One extra run with
the ``passthrough`` policy and no emulator is the base controller alone. The robot publishes
ground truth; this process records it on the robot side and scores each run with
``tools.pipeline.impulse_protocol.kick_response``: mean |true v_y - commanded v_y| over the 2 s after each kick.
Writes the JSON and a heat map of the error relative to passthrough, and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile

import numpy as np
import yaml

from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.pipeline import provenance
from tools.pipeline.impulse_protocol import KICK_TIMES_S, RESPONSE_WINDOW_S
from tools.operate.truth_recorder import TruthRecorder
from tools.operate.link_emulator import parse_summary as parse_link_summary
from tools.operate.process_group import ProcessGroup, python_module
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT
from common.lcm_url import private_udpm_url

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = "config/scenarios/impulses_fig6.yaml"
TIMELINE = "config/timelines/forward_1ms.yaml"
LOSSES_PERCENT = (0.0, 5.0, 10.0, 20.0, 40.0)
DELAYS_MS = (0.0, 20.0, 40.0, 80.0)
WALL_TIMEOUT_FACTOR = 8.0  # a run may take this many times its robot time before it is given up


def _fault_file(directory: pathlib.Path, loss_percent: float, delay_ms: float) -> pathlib.Path:
    """A link fault YAML for one cell."""
    drop = {"drop_probability": loss_percent / 100.0}
    path = directory / f"loss{loss_percent:g}_delay{delay_ms:g}.yaml"
    path.write_text(yaml.safe_dump({"description": "link sweep cell", "robot_to_adapter": {"default": drop},
                                    "adapter_to_robot": {"default": {**drop, "delay_ms": delay_ms}}}))
    return path


def run_cell(*, policy: str, mode: str, duration_s: float, seed: int, fault_file: pathlib.Path | None) -> dict:
    """One launch; the kick response, the robot's counters and the emulator's counts."""
    url = private_udpm_url()
    argv = python_module("tools.operate.launch", "--lcm-url", url, "--timeline", TIMELINE, "--scenario", SCENARIO,
                         "--mode", mode, "--duration", str(duration_s), "--policy", policy, "--seed", str(seed),
                         "--ground-truth", *(["--link-faults", str(fault_file)] if fault_file else []))
    recorder = TruthRecorder(url)
    try:
        with ProcessGroup(cwd=REPO_ROOT, env={**SINGLE_THREAD_ENVIRONMENT, **os.environ}) as group:
            launch = group.start("launch", argv)
            code = launch.wait(60.0 + WALL_TIMEOUT_FACTOR * duration_s)
    finally:
        arrays = recorder.close()
    robot = parse_robot_summary(launch.output) or {}
    link = parse_link_summary(launch.output) if fault_file else None
    response = post_kick_error(arrays)
    return {"exit_status": code, "fell": robot.get("fell"), "samples": int(arrays["time_s"].size),
            "post_kick_error_mps": None if not response else float(np.mean(response)),
            "post_kick_error_per_kick_mps": response,
            "robot": {key: robot.get(key) for key in ("tapes_accepted", "tape_expirations", "expired_ticks",
                                                     "overruns", "misses", "resends", "realtime_factor",
                                                     "max_abs_delta_u", "roundtrip_ms_p50")},
            "link_dropped": None if link is None else _total(link, "dropped"),
            "link_relayed": None if link is None else _total(link, "relayed")}


def post_kick_error(arrays: dict[str, np.ndarray]) -> list[float]:
    """Mean |true v_y - u_y| over the window after each kick the run covered (``kick_response``'s "mean")."""
    t = arrays["time_s"]
    error = np.abs(arrays["true_vy"] - arrays["u_vy"])
    means = []
    for kick in KICK_TIMES_S:
        window = (t >= kick) & (t < kick + RESPONSE_WINDOW_S)
        if t.size and t[-1] >= kick + RESPONSE_WINDOW_S - 0.01:
            means.append(float(error[window].mean()))
    return means


def _total(link_summary: dict, counter: str) -> int:
    """One counter summed over directions and channels."""
    return sum(counts[counter] for per_channel in link_summary["counts"].values() for counts in per_channel.values())


def sweep(*, losses: tuple[float, ...] = LOSSES_PERCENT, delays_ms: tuple[float, ...] = DELAYS_MS,
          policy: str = "mpc", mode: str = "realtime", duration_s: float = 24.0, seed: int = 0,
          log=print) -> dict:
    """The passthrough baseline and every loss x delay cell."""
    baseline = run_cell(policy="passthrough", mode=mode, duration_s=duration_s, seed=seed, fault_file=None)
    log(f"passthrough: post-kick error {baseline['post_kick_error_mps']}")
    cells = []
    with tempfile.TemporaryDirectory(prefix="link_sweep_") as directory:
        for loss in losses:
            for delay in delays_ms:
                cell = run_cell(policy=policy, mode=mode, duration_s=duration_s, seed=seed,
                                fault_file=_fault_file(pathlib.Path(directory), loss, delay))
                cells.append({"loss_percent": loss, "delay_ms": delay, **cell})
                log(f"loss {loss:g} %, delay {delay:g} ms: post-kick error {cell['post_kick_error_mps']}, "
                    f"fell {cell['fell']}, dropped {cell['link_dropped']}")
    return {"policy": policy, "mode": mode, "duration_s": duration_s, "seed": seed, "scenario": SCENARIO,
            "timeline": TIMELINE, "loss_applies_to": "both directions, every channel",
            "delay_applies_to": "adapter_to_robot, every channel", "passthrough": baseline, "cells": cells}


def _ratio_grid(result: dict) -> tuple[list[float], list[float], np.ndarray]:
    """Losses, delays and the error of each cell divided by passthrough's (NaN when missing)."""
    losses = sorted({cell["loss_percent"] for cell in result["cells"]})
    delays = sorted({cell["delay_ms"] for cell in result["cells"]})
    base = result["passthrough"]["post_kick_error_mps"]
    grid = np.full((len(losses), len(delays)), np.nan)
    for cell in result["cells"]:
        if cell["post_kick_error_mps"] is not None and base:
            grid[losses.index(cell["loss_percent"]), delays.index(cell["delay_ms"])] = cell["post_kick_error_mps"] / base
    return losses, delays, grid


def table(result: dict) -> str:
    """Markdown table: post-kick error (m/s) and its ratio to passthrough per loss x delay."""
    losses, delays, grid = _ratio_grid(result)
    errors = {(c["loss_percent"], c["delay_ms"]): c for c in result["cells"]}
    base = result["passthrough"]["post_kick_error_mps"]
    lines = [f"passthrough (base controller alone): {base:.4f} m/s; cells: {result['policy']} policy, "
             f"error m/s (ratio to passthrough){'' if all(not c['fell'] for c in result['cells']) else ', F = fell'}",
             "| loss \\ delay | " + " | ".join(f"{d:g} ms" for d in delays) + " |",
             "|---" * (len(delays) + 1) + "|"]
    for i, loss in enumerate(losses):
        row = []
        for j, delay in enumerate(delays):
            cell = errors[(loss, delay)]
            value = cell["post_kick_error_mps"]
            row.append("n/a" if value is None else f"{value:.4f} ({grid[i, j]:.2f}){' F' if cell['fell'] else ''}")
        lines.append(f"| {loss:g} % | " + " | ".join(row) + " |")
    return "\n".join(lines)


def plot(result: dict, path: pathlib.Path) -> None:
    """Heat map of the error ratio to passthrough (below 1: the framework still helps)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    losses, delays, grid = _ratio_grid(result)
    figure, axes = plt.subplots(figsize=(6.4, 4.8))
    image = axes.imshow(grid, cmap="RdYlGn_r", vmin=0.0, vmax=max(1.5, float(np.nanmax(grid))), origin="lower")
    for i in range(len(losses)):
        for j in range(len(delays)):
            axes.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=10)
    axes.set_xticks(range(len(delays)), [f"{d:g}" for d in delays])
    axes.set_yticks(range(len(losses)), [f"{loss:g}" for loss in losses])
    axes.set_xlabel("added delay adapter -> robot (ms)")
    axes.set_ylabel("loss, both directions (%)")
    base = result["passthrough"]["post_kick_error_mps"]
    axes.set_title(f"post-kick |v_y| error / passthrough ({base:.3f} m/s)\n{result['policy']} policy, "
                   f"{result['mode']} mode, Figure 6 kicks")
    figure.colorbar(image, ax=axes, label="error ratio (lower is better)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)


def run(*, losses: tuple[float, ...], delays_ms: tuple[float, ...], policy: str, mode: str, duration_s: float,
        seed: int, out: str, png: str) -> int:
    """Sweep, write the JSON and PNG, print the table."""
    block = provenance.record(seeds=[seed])
    result = sweep(losses=losses, delays_ms=delays_ms, policy=policy, mode=mode, duration_s=duration_s, seed=seed)
    out_path = provenance.write_json({**result, "provenance": block}, out)
    plot(result, pathlib.Path(png))
    print(table(result))
    print(f"wrote {out_path} and {png}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and sweep."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--losses", type=float, nargs="+", default=list(LOSSES_PERCENT), help="percent")
    parser.add_argument("--delays", type=float, nargs="+", default=list(DELAYS_MS), help="ms")
    parser.add_argument("--policy", default="mpc")
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--duration", type=float, default=24.0, help="robot time per run, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/link_sweep.json")
    parser.add_argument("--png", default="results/link_sweep.png")
    parser.add_argument("--table-from", default=None, help="print the table of an existing JSON and stop")
    args = parser.parse_args(argv)
    if args.table_from:
        print(table(json.loads(pathlib.Path(args.table_from).read_text())))
        return 0
    return run(losses=tuple(args.losses), delays_ms=tuple(args.delays), policy=args.policy, mode=args.mode,
               duration_s=args.duration, seed=args.seed, out=args.out, png=args.png)


if __name__ == "__main__":
    sys.exit(main())
