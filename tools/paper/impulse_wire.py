"""Figure 6 over the wire: one ``tools.operate.launch`` run (robot and adapter as two LCM processes) per case.

    python -m tools.paper.impulse_wire --point forward_trot --policy mpc --form paper --seed 0 [--mode realtime]

The robot publishes ground truth (``--ground-truth``); a recorder on the robot side of the wire keeps
the true body velocity and the operator command by robot time, and the run is scored as the in-process
one (``tools.pipeline.impulse_protocol.kick_response``): mean |true - commanded| along the kick over the 2 s after
each kick. The robot's own counters (overruns in real-time mode, tapes, expirations) go with the score,
so a run on a loaded host says how loaded it was. Scores use the samples at whole adapter periods
(50 Hz), the instants an in-process run records.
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

from common.stop_flag import SINGLE_THREAD_ENVIRONMENT
from common.timing import ADAPTER_PERIOD_S
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary
from tools.operate.process_group import ProcessGroup, python_module
from tools.operate.truth_recorder import TruthRecorder
from common.lcm_url import private_udpm_url

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
MICROSECONDS_PER_SECOND = 1_000_000
WALL_TIMEOUT_FACTOR = 8.0  # a run may take this many times its robot time before it is given up
STARTUP_ALLOWANCE_S = 90.0  # wall time for the parts to load before the robot's clock starts
ROBOT_COUNTERS = ("overruns", "tapes_accepted", "tape_expirations", "expired_ticks", "misses", "resends",
                  "realtime_factor", "max_abs_delta_u", "roundtrip_ms_p50", "safety_fallbacks")


def at_adapter_ticks(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The samples at whole adapter periods (50 Hz), the instants an in-process run records.

    Scoring both paths on the same instants matters: over 2 s the 500 Hz and the 50 Hz mean of the
    post-kick error differ by a few percent (the gait's 0.26 s cycle is in the signal).
    """
    period_us = int(round(ADAPTER_PERIOD_S * MICROSECONDS_PER_SECOND))
    ticks = np.round(arrays["time_s"] * MICROSECONDS_PER_SECOND).astype(np.int64)
    keep = ticks % period_us == 0
    return {name: values[keep] for name, values in arrays.items()}


def write_case_files(directory: pathlib.Path, command: tuple, impulses: list[dict],
                     policy_config: dict | None) -> dict[str, str | None]:
    """Timeline, scenario and policy config YAML files for one case."""
    files = {"timeline": directory / "timeline.yaml", "scenario": directory / "scenario.yaml"}
    files["timeline"].write_text(yaml.safe_dump([{"t": 0.0, "command": list(command)}]))
    files["scenario"].write_text(yaml.safe_dump({"disturbances": {"impulses": impulses}}))
    paths = {key: str(path) for key, path in files.items()}
    paths["policy_config"] = None
    if policy_config is not None:
        (directory / "policy.yaml").write_text(yaml.safe_dump(policy_config))
        paths["policy_config"] = str(directory / "policy.yaml")
    return paths


def run_case(*, command: tuple, impulses: list[dict], policy: str, policy_config: dict | None, seed: int,
             duration_s: float, mode: str = "realtime", url: str | None = None,
             link_faults: str | None = None, realtime_scheduling: bool = False) -> tuple[dict, dict]:
    """One two-process run; the recorded arrays and the robot's summary counters (with the exit status).

    ``url`` defaults to a udpm URL with ttl=0 on a random port of its own; ``link_faults`` (a fault
    YAML) puts ``tools.operate.link_emulator`` between robot and adapter; ``realtime_scheduling`` runs robot and
    adapter under SCHED_FIFO on a CPU each (``tools.operate.launch --realtime-scheduling``).
    """
    url = url or private_udpm_url()
    with tempfile.TemporaryDirectory(prefix="impulse_wire_") as directory:
        files = write_case_files(pathlib.Path(directory), command, impulses, policy_config)
        argv = python_module("tools.operate.launch", "--lcm-url", url, "--timeline", files["timeline"],
                             "--scenario", files["scenario"], "--mode", mode, "--duration", str(duration_s),
                             "--policy", policy, "--seed", str(seed), "--ground-truth",
                             *(["--policy-config", files["policy_config"]] if files["policy_config"] else []),
                             *(["--link-faults", link_faults] if link_faults else []),
                             *(["--realtime-scheduling"] if realtime_scheduling else []))
        recorder = TruthRecorder(url)
        try:
            with ProcessGroup(cwd=REPO_ROOT, env={**SINGLE_THREAD_ENVIRONMENT, **os.environ}) as group:
                launch = group.start("launch", argv)
                code = launch.wait(STARTUP_ALLOWANCE_S + WALL_TIMEOUT_FACTOR * duration_s)
        finally:
            arrays = recorder.close()
    robot = parse_robot_summary(launch.output) or {}
    counters = {key: robot.get(key) for key in ROBOT_COUNTERS}
    return arrays, {"exit_status": code, "fell": robot.get("fell"), "samples": int(arrays["time_s"].size),
                    **counters}


def main(argv: list[str] | None = None) -> int:
    """Run one case and print its score and counters."""
    from tools.pipeline.impulse_protocol import OPERATING_POINTS, PAPER_FORMS, impulse_schedule, kick_response, kick_times
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--point", choices=list(OPERATING_POINTS), default="forward_trot")
    parser.add_argument("--policy", default="mpc")
    parser.add_argument("--form", choices=list(PAPER_FORMS), default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=24.0)
    parser.add_argument("--mode", choices=("realtime", "lockstep", "fast"), default="realtime")
    parser.add_argument("--link-faults", default=None, help="fault YAML for tools.operate.link_emulator between the two")
    args = parser.parse_args(argv)
    command, axis = OPERATING_POINTS[args.point]
    arrays, counters = run_case(command=command, impulses=impulse_schedule(axis, args.seed), policy=args.policy,
                                policy_config=PAPER_FORMS[args.form], seed=args.seed, duration_s=args.duration,
                                mode=args.mode, link_faults=args.link_faults)
    print(json.dumps({**counters, **kick_response(at_adapter_ticks(arrays), axis, kick_times(args.seed))}))
    return 0 if counters["exit_status"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
