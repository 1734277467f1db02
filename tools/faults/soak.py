"""Soak: the two-process stack under the paper's disturbances for a long run, sampled every 10 s.

    python -m tools.faults.soak --minutes 60 [--out results/soak.json] [--plot results/soak.png] [--seed 0]

Runs robot and adapter (``mpc+finetune``) in lockstep with an operator timeline, all through the
launcher's part commands. ``--minutes`` are minutes of ROBOT time: in lockstep the robot waits for
each 20 ms answer, so wall time depends on the host (about 2x real time on 2 shared cores).
The scenario and timeline are generated for the requested length into a temporary directory:
the water box for the whole run (a payload cannot come and go), and the other two disturbances
taking turns every ``DISTURBANCE_CYCLE_S``: the Figure 4 gravity sway for the first half, then
Figure 6 kicks (4.5 N s lateral, heading frame, alternating sign) every ``KICK_EVERY_S``; under a
command cycle of forward 1 m/s, lateral 0.33 m/s, 0.33 rad/s turn at 1 m/s, and standing.

Every 10 s of robot time (the robot's progress line, ``report_every_s`` set through a link
profile) one sample is taken, with the wall time it was taken at: RSS of both processes
(``/proc/<pid>/status``), their LCM sockets' UDP receive queues and drops (``/proc``), the
adapter's filter covariance traces and weight norms (latest ``adapter_status_t`` and the maxima
since the previous sample), and the tape latency p50/p99 over the window (the robot's own round
trip, state published -> answering tape received, from its progress line).
``tools.faults.soak_report`` turns the samples into the pass criteria, the JSON and the plot.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import sys
import tempfile
import time
import urllib.parse

import yaml
from tqdm import tqdm

from tools.operate.launch import part_commands
from common.lcm_url import multicast_self_test
from tools.operate.process_group import ProcessGroup
from tools.faults.soak_probes import StatusListener, resident_set_bytes, udp_queues
from tools.faults.soak_report import write_results
from tools.pipeline import provenance
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT, StopFlag
from common.lcm_url import private_udpm_url

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
SAMPLE_EVERY_S = 10.0  # robot time between samples
KICK_EVERY_S = 5.0  # robot time between Figure 6 kicks
KICK_NS = 4.5  # lateral impulse, N s (paper Figure 6)
FIRST_KICK_S = 5.0
# Command cycle: (duration s, [yaw rate rad/s, forward m/s, lateral m/s]).
COMMAND_CYCLE = ((20.0, (0.0, 1.0, 0.0)), (15.0, (0.0, 0.0, 0.33)), (20.0, (0.33, 1.0, 0.0)), (10.0, (0.0, 0.0, 0.0)))
DISTURBANCE_CYCLE_S = 60.0  # the gravity sway for the first half of each cycle, the kicks in the second
GRAVITY = {"enabled": True, "base_mps2": [0.0, 0.0, -9.81], "amplitude_mps2": [0.0, 1.5, 0.0], "period_s": 3.0,
           "cycle_s": DISTURBANCE_CYCLE_S, "on_s": DISTURBANCE_CYCLE_S / 2}
WATER_BOX = {"enabled": True, "inner_length_m": 0.22, "inner_width_m": 0.15, "fill_depth_m": 0.06,
             "container_mass_kg": 0.3, "damping_ratio": 0.03}
POLICY = "mpc+finetune"
POLL_S = 0.2
STARTUP_ALLOWANCE_S = 120.0  # wall time for start-up on top of the run
WALL_PER_ROBOT_S = 4.0  # give up when the run is this much slower than real time
PROGRESS = re.compile(r"t=\s*(?P<t>[\d.]+) s .*?(roundtrip p50 (?P<p50>[\d.]+) p99 (?P<p99>[\d.]+) ms n (?P<n>\d+))?$")


def private_lcm_url() -> str:
    """A ttl=0 URL on a random port of its own, so no other traffic on the host mixes in."""
    return private_udpm_url()


def scenario_mapping(duration_s: float) -> dict:
    """Scenario over ``duration_s``: the water box throughout; each cycle the gravity sway, then kicks."""
    count = int((duration_s - FIRST_KICK_S) // KICK_EVERY_S) + 1
    times = [FIRST_KICK_S + i * KICK_EVERY_S for i in range(max(count, 0))]
    times = [t for t in times if t % DISTURBANCE_CYCLE_S >= GRAVITY["on_s"]]  # kicks while the sway is off
    kicks = [{"time_s": t, "impulse_ns": [0.0, KICK_NS * (-1) ** i, 0.0], "frame": "heading"}
             for i, t in enumerate(times)]
    return {"disturbances": {"impulses": kicks, "gravity": GRAVITY, "water_box": WATER_BOX}}


def timeline_entries(duration_s: float) -> list[dict]:
    """The command cycle repeated over ``duration_s``."""
    entries, t, index = [], 0.0, 0
    while t < duration_s:
        length_s, command = COMMAND_CYCLE[index % len(COMMAND_CYCLE)]
        entries.append({"t": round(t, 6), "command": list(command)})
        t, index = t + length_s, index + 1
    return entries


def _write_inputs(directory: pathlib.Path, duration_s: float) -> dict[str, str]:
    """Scenario, timeline and link profile files; their paths."""
    files = {"scenario": scenario_mapping(duration_s), "timeline": timeline_entries(duration_s),
             "profile": {"description": "soak: a robot progress line per sample",
                         "robot_process": {"report_every_s": SAMPLE_EVERY_S}}}
    paths = {}
    for name, content in files.items():
        path = directory / f"soak_{name}.yaml"
        path.write_text(yaml.safe_dump(content, sort_keys=False))
        paths[name] = str(path)
    return paths


def _sample(t_s: float, match: re.Match, started_s: float, pids: dict[str, int], port: int,
            status: StatusListener) -> dict:
    """One sample at robot time ``t_s``."""
    latest, maxima = status.take()
    sample = {"robot_time_s": t_s, "wall_s": round(time.monotonic() - started_s, 3),
              "tape_latency_ms_p50": float(match["p50"]) if match["p50"] else None,
              "tape_latency_ms_p99": float(match["p99"]) if match["p99"] else None,
              "tape_latency_count": int(match["n"]) if match["n"] else 0,
              "filters": latest, "filters_max": maxima}
    for name, pid in pids.items():
        queue = udp_queues(pid, port)
        sample[f"rss_bytes_{name}"] = resident_set_bytes(pid)
        sample[f"udp_rx_queue_bytes_{name}"] = queue.rx_queue_bytes if queue else None
        sample[f"udp_drops_{name}"] = queue.drops if queue else None
    return sample


def _follow(group: ProcessGroup, stop: StopFlag, deadline_s: float, started_s: float, port: int,
            status: StatusListener, bar: tqdm) -> tuple[list[dict], str | None]:
    """Sample at each robot progress line until the robot exits, moving ``bar`` to its robot time; (samples,
    failure or None)."""
    robot, samples, seen = group.children["robot"], [], 0
    pids = {name: group.children[name].process.pid for name in ("robot", "adapter")}
    while True:
        lines = robot.output.splitlines()
        for line in lines[seen:]:
            match = PROGRESS.search(line)
            if match and line.startswith("t="):
                samples.append(_sample(float(match["t"]), match, started_s, pids, port, status))
                bar.update(round(float(match["t"])) - bar.n)
        seen = len(lines)
        if robot.returncode is not None:
            return samples, None
        for name, child in group.children.items():
            if child.returncode not in (None, 0):
                return samples, f"{name} exited with status {child.returncode}"
        if stop() or time.monotonic() > deadline_s:
            return samples, "stopped" if stop() else "wall-time limit reached"
        time.sleep(POLL_S)


def run(*, minutes: float, out: str, plot: str | None, seed: int = 0, warmup_s: float = 120.0,
        echo=sys.stdout) -> dict:
    """Run the soak for ``minutes`` of robot time, write the JSON (and plot); returns the results."""
    duration_s = minutes * 60.0
    block = provenance.record(seeds=[seed])
    url = private_lcm_url()
    ok, message = multicast_self_test(url)
    if not ok:
        raise RuntimeError(message)
    port = urllib.parse.urlparse(url).port
    stop = StopFlag()
    stop.install()
    environment = {**SINGLE_THREAD_ENVIRONMENT, **os.environ}
    with tempfile.TemporaryDirectory(prefix="soak_") as directory:
        inputs = _write_inputs(pathlib.Path(directory), duration_s)
        commands = part_commands(timeline=inputs["timeline"], mode="lockstep", duration_s=duration_s, lcm_url=url,
                                 policy=POLICY, policy_config=None, scenario=inputs["scenario"], seed=seed,
                                 profile=inputs["profile"], ground_truth=False, adapter=True)
        status = StatusListener(url)
        started_s = time.monotonic()
        deadline_s = started_s + STARTUP_ALLOWANCE_S + WALL_PER_ROBOT_S * duration_s
        try:
            with ProcessGroup(cwd=REPO_ROOT, env=environment, echo=echo) as group:
                for name, argv in commands.items():
                    group.start(name, argv)
                with tqdm(total=round(duration_s), desc="soak", unit="robot s", file=sys.stderr) as bar:
                    samples, failure = _follow(group, stop, deadline_s, started_s, port, status, bar)
                codes = group.stop_all()
                outputs = {name: child.output for name, child in group.children.items()}
        finally:
            status.close()
    run_info = {"minutes_robot_time": minutes, "seed": seed, "policy": POLICY, "lcm_url": url,
                "wall_s": round(time.monotonic() - started_s, 1), "exit_codes": codes, "failure": failure,
                "status_messages": status.messages, "status_non_finite": status.non_finite,
                "warmup_s": warmup_s, "sample_every_s": SAMPLE_EVERY_S, "kick_every_s": KICK_EVERY_S,
                "command_cycle": [list(entry) for entry in COMMAND_CYCLE], "provenance": block}
    return write_results(samples, outputs, run_info, out=out, plot=plot)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, soak, print the result; exit 0 when the soak passed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="robot time to run, minutes")
    parser.add_argument("--out", default=str(REPO_ROOT / "results" / "soak.json"))
    parser.add_argument("--plot", default=str(REPO_ROOT / "results" / "soak.png"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warmup", type=float, default=120.0, help="robot s before the RSS baseline")
    parser.add_argument("--quiet", action="store_true", help="do not echo the processes' output")
    args = parser.parse_args(argv)
    results = run(minutes=args.minutes, out=args.out, plot=args.plot or None, seed=args.seed,
                  warmup_s=args.warmup, echo=None if args.quiet else sys.stdout)
    return 0 if results["pass"]["all"] else 1


if __name__ == "__main__":
    sys.exit(main())
