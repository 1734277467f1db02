"""Launch robot, adapter and operator timeline together, show their output, stop them together.

    python -m tools.operate.launch --timeline config/timelines/forward_1ms.yaml --mode lockstep [--duration 10] \
        [--policy passthrough] [--scenario FILE] [--seed 0] [--lcm-url URL] [--config PROFILE] [--ground-truth]
        [--link-faults config/link_faults/loss20.yaml]

Each part runs as its own process (``robot_sim.robot_process``, ``adapter.adapter_process``,
``tools.operate.operator_timeline``) and its output is shown prefixed with its name. The run ends when
the robot has run ``--duration`` seconds of robot time (or fell, or a part failed; without
``--duration``, or with 0 or inf, it runs until Ctrl-C or SIGTERM); then the
others are stopped with SIGINT, then SIGTERM, then SIGKILL, each with a bounded wait. Ctrl-C stops
everything the same way. In lockstep mode robot and adapter wait for the timeline's commands
(``--sync-operator``), so the whole run is deterministic for a seed.
Exit status: 0 when every part succeeded, 1 when any failed (the robot fell, a part crashed or
could not start), 130 after Ctrl-C.
The robot starts once the adapter reports that it listens (its models loaded), so a real-time
run is adapted from its first seconds. With ``--link-faults FILE`` a fourth part, ``tools.operate.link_emulator``, sits between robot and adapter:
robot and timeline use the LCM URL, the adapter the same URL with the port one higher, and the
emulator relays every channel between the two with the file's faults.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

from common.duration import add_duration_argument, as_argument
from common.lcm_url import add_lcm_url_argument, multicast_self_test, resolve_lcm_url_saying
from common.link_profile import load_profile
from common.realtime import ADAPTER_RT_PRIORITY, OPERATOR_RT_PRIORITY, ROBOT_RT_PRIORITY, two_process_options
from common.stop_flag import SINGLE_THREAD_ENVIRONMENT, StopFlag
from tools.operate.link_emulator import READY_LINE, adapter_side_url
from tools.operate.link_faults import load_link_faults
from tools.operate.process_group import ProcessGroup, python_module, wait_for_line

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
POLL_S = 0.1
LINK_STARTUP_S = 30.0  # longest wait for the link emulator to subscribe before the others start
ADAPTER_STARTUP_S = 60.0  # longest wait for the adapter to load its models before the robot starts
READY_LINES = {"adapter": "waiting for robot states"}  # part -> line it prints once it listens
EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130


def part_commands(*, timeline: str, mode: str, duration_s: float | None, lcm_url: str, policy: str,
                  policy_config: str | None, scenario: str | None, seed: int, profile: str | None,
                  ground_truth: bool, adapter: bool, link_faults: str | None = None,
                  viewer: bool = False, realtime_scheduling: bool = False) -> dict[str, list[str]]:
    """argv of each part, in start order.

    ``realtime_scheduling``: robot and adapter run under SCHED_FIFO, each pinned to a CPU of its own
    (``common.realtime.two_process_options``, the processes' own default priorities), and the timeline
    on the adapter's CPU above it (a synced lockstep adapter waits for its command at every point).
    """
    robot_rt, adapter_rt = (two_process_options(ROBOT_RT_PRIORITY, ADAPTER_RT_PRIORITY) if realtime_scheduling
                            else ((), ()))
    operator_rt = ("--rt-priority", str(OPERATOR_RT_PRIORITY), "--cpus", adapter_rt[-1]) if adapter_rt else ()
    common = ["--lcm-url", lcm_url] + (["--config", profile] if profile else [])
    sync = ["--sync-operator"] if mode == "lockstep" else []
    commands = {}
    adapter_url = lcm_url
    if link_faults is not None:
        adapter_url = adapter_side_url(lcm_url)
        commands["link"] = python_module("tools.operate.link_emulator", "--robot-url", lcm_url, "--adapter-url", adapter_url,
                                         "--config", link_faults, "--seed", str(seed))
    if adapter:
        adapter_common = ["--lcm-url", adapter_url] + (["--config", profile] if profile else [])
        commands["adapter"] = python_module("adapter.adapter_process", "--policy", policy, *adapter_common, *sync,
                                            *adapter_rt,
                                            *(["--policy-config", policy_config] if policy_config else []))
    commands["operator"] = python_module("tools.operate.operator_timeline", "--timeline", timeline, *common,
                                         *operator_rt)
    commands["robot"] = python_module("robot_sim.robot_process", "--mode", mode, "--duration", as_argument(duration_s),
                                      "--seed", str(seed), *common, *sync, *robot_rt,
                                      *(["--scenario", scenario] if scenario else []),
                                      *(["--ground-truth"] if ground_truth else []),
                                      *(["--viewer"] if viewer else []))
    return commands


def _first_failure(group: ProcessGroup) -> str | None:
    """Name of a part that exited with an error while the robot still runs, if any."""
    for name, child in group.children.items():
        code = child.returncode
        if name != "robot" and code is not None and code != 0:
            return name
    return None


def run(*, timeout_s: float | None = None, echo=sys.stdout, **parts) -> int:
    """Start the parts, wait for the robot, stop the rest; returns the exit status."""
    ok, message = multicast_self_test(parts["lcm_url"])
    if not ok:
        print(message, file=echo, flush=True)
        return EXIT_FAILED
    stop = StopFlag()
    stop.install()
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    environment = {**SINGLE_THREAD_ENVIRONMENT, **os.environ}  # three processes share the cores already
    with ProcessGroup(cwd=REPO_ROOT, env=environment, echo=echo) as group:
        failed = None
        for name, argv in part_commands(**parts).items():
            child = group.start(name, argv)
            if name == "link" and not wait_for_line(child, READY_LINE, LINK_STARTUP_S):
                failed = "the link emulator did not start"
                break
            if name in READY_LINES and not wait_for_line(child, READY_LINES[name], ADAPTER_STARTUP_S):
                exited = child.returncode is not None
                failed = (f"the {name} exited (status {child.returncode}) before it listened" if exited
                          else f"the {name} did not say it was listening within {ADAPTER_STARTUP_S:g} s; on a first "
                               f"run numba may still be compiling its kernels (minutes here): run `python -m "
                               f"tools.operate.warm_caches` once (make setup does), then launch again")
                break
        robot = group.children.get("robot")
        if robot is None:
            group.stop_all()
            print(f"[launch] failed: {failed}", file=echo, flush=True)
            return EXIT_FAILED
        while robot.returncode is None and not stop() and failed is None:
            if deadline is not None and time.monotonic() > deadline:
                failed = f"timeout after {timeout_s:g} s"
                break
            failed = _first_failure(group)
            time.sleep(POLL_S)
        codes = group.stop_all()
    for name, code in codes.items():
        print(f"[launch] {name} exited with status {code}", file=echo, flush=True)
    if stop():
        print(f"[launch] stopped by {stop.signal_name}", file=echo, flush=True)
        return EXIT_INTERRUPTED
    if failed is not None:
        print(f"[launch] failed: {failed}", file=echo, flush=True)
        return EXIT_FAILED
    return EXIT_OK if all(code == 0 for code in codes.values()) else EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and launch."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timeline", default=str(REPO_ROOT / "config" / "timelines" / "forward_1ms.yaml"))
    parser.add_argument("--mode", choices=("realtime", "fast", "lockstep"), default="lockstep")
    add_duration_argument(parser)
    parser.add_argument("--policy", default="passthrough")
    parser.add_argument("--policy-config", default=None)
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--seed", type=int, default=0)
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML passed to every part")
    parser.add_argument("--ground-truth", action="store_true")
    parser.add_argument("--no-adapter", action="store_true", help="robot and timeline only")
    parser.add_argument("--viewer", action="store_true", help="the robot opens MuJoCo's viewer (needs a display)")
    parser.add_argument("--timeout", type=float, default=None, help="give up after this many wall seconds")
    parser.add_argument("--realtime-scheduling", action="store_true",
                        help="robot and adapter under SCHED_FIFO, each pinned to a CPU, the timeline beside the "
                             "adapter (needs root or CAP_SYS_NICE; --mode realtime or lockstep)")
    parser.add_argument("--link-faults", default=None,
                        help="link fault YAML: put tools.operate.link_emulator between robot and adapter")
    args = parser.parse_args(argv)
    if args.link_faults is not None:
        load_link_faults(args.link_faults)  # a bad file fails here, naming the key, before anything starts
    if args.no_adapter and args.mode == "lockstep":
        parser.error("lockstep needs the adapter; use --mode fast or realtime with --no-adapter")
    if args.realtime_scheduling and args.mode == "fast":
        parser.error("--realtime-scheduling is for --mode realtime or lockstep (the fast loop never sleeps, so it "
                     "would hold a CPU to itself); drop it or use another mode")
    url = resolve_lcm_url_saying(args.lcm_url, load_profile(args.config).lcm_url, "[launch]")
    return run(timeout_s=args.timeout, timeline=args.timeline, mode=args.mode, duration_s=args.duration,
               lcm_url=url, policy=args.policy, policy_config=args.policy_config, scenario=args.scenario,
               seed=args.seed, profile=args.config, ground_truth=args.ground_truth, adapter=not args.no_adapter,
               link_faults=args.link_faults, viewer=args.viewer, realtime_scheduling=args.realtime_scheduling)


if __name__ == "__main__":
    sys.exit(main())
