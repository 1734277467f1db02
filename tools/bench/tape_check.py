"""Whether this checkout's adapter tick gives another checkout's tapes to the bit, on that checkout's own run.

    python -m tools.bench.tape_check --against DIR [--run-s 10] [--config JSON]

``DIR`` is another checkout of the project (e.g. ``git archive d52989e | tar -x -C DIR``). A process
in ``DIR`` runs the bench's closed loop (the default scenario with the kicks of
`tools.bench.adapter_qp_problems`, 1 m/s) with its `mpc+finetune` policy and keeps every observation,
tape and status; this process replays those observations through its own policy and compares tick
by tick: the tapes, du_ss, the tape's source and every status field but the measured solve time.
Equal tapes on equal observations mean an equal closed loop, so one run checks the whole run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import pickle
import subprocess
import sys
import tempfile

import numpy as np

RUN_TIMEOUT_S = 900.0
RECORD = """
import pickle, sys, json
from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.bench.adapter_qp_problems import _kick_schedule
from tools.pipeline.closed_loop import constant_command, run_closed_loop
path, run_s, config = sys.argv[1], float(sys.argv[2]), json.loads(sys.argv[3]) or None
policy, kept = make_policy("mpc+finetune", config), []
class Recorder:
    def reset(self): policy.reset()
    def act(self, observation):
        output = policy.act(observation)
        kept.append((observation, output.tape.copy(), policy.offset.copy(), output.status, int(output.source)))
        return output
sim = build_simulation(load_scenario(overrides={"disturbances": {"impulses": _kick_schedule()}}), seed=0)
sim.reset()
run_closed_loop(sim, Recorder(), constant_command([0.0, 1.0, 0.0]), run_s)
pickle.dump(kept, open(path, "wb"))
"""


def status_fields(status) -> list:
    """Every field of a PolicyStatus but the solve time (a clock reading), arrays as lists."""
    values = [(field.name, getattr(status, field.name)) for field in dataclasses.fields(status)
              if field.name != "solve_time_ms"]
    return [(name, value.tolist() if isinstance(value, np.ndarray) else value) for name, value in values]


def record_in(root: pathlib.Path, run_s: float, config: dict | None) -> list:
    """The other checkout's run: (observation, tape, du_ss, status, source) per tick."""
    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "run.pickle"
        subprocess.run([sys.executable, "-c", RECORD, str(path), str(run_s), json.dumps(config or {})], cwd=root,
                       env={**os.environ, "PYTHONPATH": str(root)}, check=True, timeout=RUN_TIMEOUT_S)
        with path.open("rb") as stream:
            return pickle.load(stream)


def replay(kept: list, config: dict | None) -> list[str]:
    """This checkout's policy on the kept observations; one line per tick that differs (empty: all equal)."""
    from adapter.policy import make_policy

    policy, differences = make_policy("mpc+finetune", config), []
    policy.reset()
    for tick, (observation, tape, offset, status, source) in enumerate(kept):
        output = policy.act(observation)
        same = (np.array_equal(output.tape, tape) and np.array_equal(policy.offset, offset)
                and int(output.source) == source and status_fields(output.status) == status_fields(status))
        if not same:
            differences.append(f"tick {tick}: tape differs by {np.max(np.abs(output.tape - tape)):.3g}")
    return differences


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, help="another checkout of the project")
    parser.add_argument("--run-s", type=float, default=10.0)
    parser.add_argument("--config", default="{}", help="policy config as JSON, for both checkouts")
    args = parser.parse_args(argv)
    against = pathlib.Path(args.against).resolve()
    if not (against / "adapter" / "framework_policy.py").is_file():
        raise SystemExit(f"{against}: not a checkout of this project (no adapter/framework_policy.py)")
    config = json.loads(args.config) or None
    kept = record_in(against, args.run_s, config)
    differences = replay(kept, config)
    print(f"{len(kept)} ticks replayed: " + ("tapes, du_ss and statuses equal to the bit" if not differences
                                               else f"{len(differences)} differ, first: {differences[0]}"))
    return 1 if differences else 0


if __name__ == "__main__":
    sys.exit(main())
