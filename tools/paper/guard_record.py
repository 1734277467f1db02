"""Record the harm guard's inputs over an in-process run, for the recorded-sequence tests (tests/data/guard_*.npz).

    python -m tools.paper.guard_record gravity_sway --out tests/data/guard_gravity_sway.npz

Each tick's inputs to ``HarmGuard.update`` (time, the MPC's proposed tape, the error, roll/pitch/yaw and the
velocity history with its times) are kept for the ticks within ``--from-s`` .. ``--to-s``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from adapter import harm_guard
from adapter.policy import make_policy
from robot_sim.batch import SimulationCache
from robot_sim.scenario import load_scenario
from tools.pipeline.closed_loop import run_closed_loop

RECORDINGS = {  # name -> (scenario, policy, policy config, schedule factory, seed)
    "gravity_sway": ("config/scenarios/gravity_fig4.yaml", "mpc+finetune", "figure4_matched", "figure4", 0),
}


def _config(name: str) -> dict:
    """The policy config of a recording, with the numpy guard (the one whose update is recorded)."""
    if name == "figure4_matched":  # Figure 4's matched run at its seed-0 setting (results/gravity.json)
        from tools.paper.figure4 import RUN_SETTINGS, _mlp_filter

        config = _mlp_filter(2.31, *RUN_SETTINGS["matched"])
    else:
        raise ValueError(f"unknown policy config {name!r}")
    return {**config, "harm_guard": {"compiled": False}}


def _schedule(name: str):
    if name == "figure4":
        from tools.paper.figure4 import GravitySchedule

        return GravitySchedule()
    raise ValueError(f"unknown schedule {name!r}")


def record(name: str, from_s: float, to_s: float) -> dict[str, np.ndarray]:
    """Run recording ``name`` to ``to_s`` and return the guard's inputs from ``from_s`` on."""
    scenario, policy_name, config, schedule, seed = RECORDINGS[name]
    rows: list[tuple] = []
    update = harm_guard.HarmGuard.update

    def recording_update(self, time_s, tape, error, rpy, velocity_history, time_history=None):
        if from_s <= time_s < to_s:
            rows.append((time_s, np.array(tape), np.array(error), np.array(rpy), np.array(velocity_history),
                         np.array(time_history)))
        return update(self, time_s, tape, error, rpy, velocity_history, time_history)

    harm_guard.HarmGuard.update = recording_update
    try:
        sim, _ = SimulationCache().start(load_scenario(scenario), seed)
        run_closed_loop(sim, make_policy(policy_name, _config(config)), _schedule(schedule), to_s)
    finally:
        harm_guard.HarmGuard.update = update
    columns = list(zip(*rows))
    length = max(len(history) for history in columns[4])  # the start of a run pads with its first sample
    velocity = [np.concatenate([np.repeat(h[:1], length - len(h), axis=0), h]) for h in columns[4]]
    times = [np.concatenate([np.repeat(h[:1], length - len(h)), h]) for h in columns[5]]
    return {"time_s": np.array(columns[0]), "tape": np.stack(columns[1]), "error": np.stack(columns[2]),
            "rpy": np.stack(columns[3]), "velocity_history": np.stack(velocity).astype(np.float32),
            "time_history": np.stack(times)}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", choices=sorted(RECORDINGS))
    parser.add_argument("--from-s", type=float, default=0.0)
    parser.add_argument("--to-s", type=float, default=8.0)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    arrays = record(args.name, args.from_s, args.to_s)
    np.savez_compressed(args.out, **arrays)
    print(f"guard_record: {len(arrays['time_s'])} ticks of {args.name} to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
