"""The per-part split of the adapter tick in this checkout and in another one, measured in alternating processes.

    python -m tools.bench.tick_compare --against DIR [--rounds 3] [--run-s 10] [--config JSON] [--cpu]

``DIR`` is another checkout of the project (e.g. ``git archive d52989e | tar -x -C DIR``). Each round
runs `tools.bench.tick_profile.timed_split` (warm-up first) in a fresh process of this checkout, then
of ``DIR``, so the host's load falls on both alike; each process reports its own parts (a checkout
splits the tick as its own tick_profile names the parts). The table gives each part's median over
the rounds of the per-run medians, and the ratio of the other checkout's over this one's. ``--cpu``
times each part by the thread's CPU time instead of the wall clock: on a host loaded by other work a
longer part is preempted more often, which its wall time counts and its CPU time does not.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
RUN_TIMEOUT_S = 900.0  # one process: warm-up and a timed run on a loaded host
SPLIT = """
import json, sys, time, types
from tools.bench import tick_profile
from adapter.policy import make_policy
config, run_s = json.loads(sys.argv[1]) or None, float(sys.argv[2])
if sys.argv[3] == "cpu":  # the timers read the thread's CPU time (both checkouts' timers call time.perf_counter)
    tick_profile.time = types.SimpleNamespace(perf_counter=time.thread_time)
tick_profile.warm_up("mpc+finetune", config)
print(json.dumps(tick_profile.timed_split(make_policy("mpc+finetune", config), run_s)))
"""


def split_in(root: pathlib.Path, run_s: float, config: dict | None, cpu: bool = False) -> dict[str, float]:
    """One process's split (median ms per part) in the checkout at ``root`` (``cpu``: the thread's CPU time)."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, "-c", SPLIT, json.dumps(config or {}), str(run_s), "cpu" if cpu else "wall"],
                         cwd=root, env=env,
                         capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare(against: pathlib.Path, rounds: int = 3, run_s: float = 10.0, config: dict | None = None,
            cpu: bool = False) -> dict:
    """Each part's median (ms) over ``rounds`` alternating runs: {"this": {...}, "against": {...}}."""
    runs: dict[str, list[dict[str, float]]] = {"this": [], "against": []}
    for _ in range(rounds):
        runs["this"].append(split_in(ROOT, run_s, config, cpu))
        runs["against"].append(split_in(against, run_s, config, cpu))
    return {name: {part: float(np.median([run.get(part, 0.0) for run in splits]))
                   for part in dict.fromkeys(key for run in splits for key in run)}
            for name, splits in runs.items()}


def render(medians: dict, against: str) -> str:
    """The comparison as a markdown table (parts of either checkout, the tick last)."""
    parts = [part for part in dict.fromkeys([*medians["against"], *medians["this"]]) if part != "tick"] + ["tick"]
    lines = [f"| part | {against} | this checkout | ratio |", "|---|---|---|---|"]
    for part in parts:
        old, new = medians["against"].get(part), medians["this"].get(part)
        ratio = f"{old / new:.1f}x" if old and new and new > 0.0 and old > 0.0 else "-"
        lines.append(f"| {part} | {'-' if old is None else f'{old:.3f}'} | {'-' if new is None else f'{new:.3f}'} "
                     f"| {ratio} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, help="another checkout of the project")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--run-s", type=float, default=10.0)
    parser.add_argument("--config", default="{}", help="policy config as JSON, for both checkouts")
    parser.add_argument("--cpu", action="store_true", help="time by the thread's CPU time (a loaded host)")
    args = parser.parse_args(argv)
    against = pathlib.Path(args.against).resolve()
    if not (against / "adapter" / "framework_policy.py").is_file():
        raise SystemExit(f"{against}: not a checkout of this project (no adapter/framework_policy.py)")
    medians = compare(against, args.rounds, args.run_s, json.loads(args.config), args.cpu)
    print(render(medians, str(against)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
