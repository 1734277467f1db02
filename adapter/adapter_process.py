"""The adapter process: the laptop side, answering the robot's states with a policy's tapes.

    python -m adapter.adapter_process --policy passthrough [--policy-config FILE] [--lcm-url URL] \
        [--config PROFILE] [--sync-operator] [--duration WALL_S] [--rt-priority [N]] [--cpus LIST]
    python -m adapter.adapter_process --offline LOG --policy NAME [--out OUT.lcm|OUT.npz] [--plot PNG]

Listens to ``adapter_state`` and ``operator_command`` (never ``ground_truth``), publishes
``adapter_tape`` and ``adapter_status``. Runs until SIGINT/SIGTERM (or ``--duration`` seconds of
wall time), then prints a summary and a JSON line. Exit status: 0 after a clean stop, 2 start-up
failure (multicast, config, unknown policy, a ``file://`` URL, real-time scheduling refused), 3
error during the run. ``--rt-priority`` runs it under SCHED_FIFO, below the robot's default
priority, and ``--cpus`` pins it (``common/realtime.py``).

``--offline LOG`` runs the policy over a recorded log's states and operator commands instead
(``adapter.offline``): nothing is published, the log is read as fast as possible, and the new
tapes and statuses go to ``--out`` (an LCM log, or NPZ arrays when it ends in ``.npz``; default
``LOG.offline.lcm``) with a plot of v, v_ss and the tape in ``--plot`` (default ``OUT.png``).
"""

from __future__ import annotations

import argparse
import functools
import pathlib
import sys
import threading
import time

import yaml

from common.lcm_url import add_lcm_url_argument, resolve_lcm_url
from common.link_profile import load_profile
from common.process_main import (EXIT_OK, EXIT_RUN_FAILED, EXIT_STARTUP_FAILED, checked_url, configure_logging,
                                 installed_stop_flag, run_loop, say)
from common.realtime import (ADAPTER_RT_PRIORITY, RealtimeRefused, RealtimeRequest, add_realtime_arguments,
                             apply_realtime, request_from_arguments)
from common.stop_flag import limit_native_threads
from common.typed_config import ConfigError

PROFILE_SECTION = "adapter_process"
KERNEL_GRACE_S = 0.2  # s without a first state after which the kernels load anyway (a lockstep robot starting)
DEFAULT_RT_PRIORITY = ADAPTER_RT_PRIORITY  # common.realtime: the robot above the adapter


def _policy_config(path: str | None) -> dict:
    """The policy's config mapping from a YAML file, empty without one."""
    if path is None:
        return {}
    with open(path, encoding="utf-8") as handle:
        raw = yaml.safe_load(handle) or {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a policy config must be a mapping")
    return raw


def _built(policy: str, policy_config: str | None, profile: str | None) -> tuple | None:
    """(link profile, loop config, policy), or None after saying what is wrong with the configuration."""
    from adapter.adapter_loop import AdapterLoopConfig
    from adapter.policy import make_policy

    try:
        link_profile = load_profile(profile)
        return (link_profile, link_profile.section(PROFILE_SECTION, AdapterLoopConfig),
                make_policy(policy, _policy_config(policy_config)))
    except (ConfigError, OSError, ValueError, yaml.YAMLError) as error:
        say(f"adapter: configuration error: {error}")
        return None


def run_offline(*, log_path: pathlib.Path, policy: str, out_path: pathlib.Path | None = None,
                plot_path: pathlib.Path | None = None, policy_config: str | None = None,
                profile: str | None = None) -> int:
    """Run ``policy`` over a recorded log, write its tapes and statuses and the plot; returns the exit status."""
    from adapter import offline

    if not log_path.is_file():
        say(f"adapter: {log_path}: no such log file (record one with `lcm-logger LOG`)")
        return EXIT_STARTUP_FAILED
    built = _built(policy, policy_config, profile)
    if built is None:
        return EXIT_STARTUP_FAILED
    _, config, chosen = built
    out_path = out_path or log_path.with_name(log_path.name + ".offline.lcm")
    plot_path = plot_path or out_path.with_name(out_path.name + ".png")
    started = time.perf_counter()
    try:
        result = offline.replay(log_path, chosen, config, log=lambda line: say(f"adapter: {line}"))
    except (OSError, ValueError) as error:
        say(f"adapter: cannot replay {log_path}: {error}")
        return EXIT_RUN_FAILED
    (offline.write_npz if out_path.suffix == ".npz" else offline.write_log)(result, out_path)
    offline.plot(result, plot_path)
    say(f"adapter: offline, policy {policy}: {result.events_read} events of {log_path} in "
        f"{time.perf_counter() - started:.2f} s wall; wrote {out_path} and {plot_path}")
    say(result.stats.report())
    return EXIT_OK


def run(*, policy: str, lcm_url: str | None, policy_config: str | None = None, profile: str | None = None,
        sync_operator: bool = False, duration_s: float | None = None,
        realtime: RealtimeRequest = RealtimeRequest()) -> int:
    """Build, self-test and serve; returns the exit status."""
    # numpy and the policies are imported here, after main() limited the native threads.
    from adapter.adapter_loop import AdapterLoop
    from adapter.lcm_bridge import AdapterLink

    from adapter.offline import log_url_refusal
    from adapter import kernels

    if not sync_operator:  # numba loads while the first states are answered on the numpy path; with operator sync
        kernels.load_in_background()  # (lockstep) they load before listening, taken before the policy's first reset
    built = _built(policy, policy_config, profile)
    if built is None:
        return EXIT_STARTUP_FAILED
    link_profile, config, chosen = built
    refusal = log_url_refusal(resolve_lcm_url(lcm_url, link_profile.lcm_url))
    if refusal is not None:
        say(f"adapter: {refusal}")
        return EXIT_STARTUP_FAILED
    url = checked_url(lcm_url, link_profile.lcm_url, config.receive_buffer_bytes)
    if url is None:
        return EXIT_STARTUP_FAILED
    stop = installed_stop_flag()
    try:
        # a lockstep robot waits for the first answer: loading in the background, the kernels finish before it, so
        # every lockstep run is the same (compiled from the second tick; the first, a warm-up hold, uses none)
        compiled = getattr(chosen, "kernels_pending", False)
        loop = AdapterLoop(chosen, functools.partial(AdapterLink, url), config, sync_operator=sync_operator,
                           stop_requested=stop, log=say, shield=stop.deferred,
                           before_lockstep=kernels.finish_loading if compiled else None)
    except ValueError as error:
        say(f"adapter: configuration error: {error}")
        return EXIT_STARTUP_FAILED
    if realtime.wanted:
        try:
            say(f"adapter: {apply_realtime(realtime)}")  # after the link, so LCM's thread gets it too
        except RealtimeRefused as error:
            say(f"adapter: {error}")
            loop.link.close()
            return EXIT_STARTUP_FAILED
    if getattr(chosen, "kernels_pending", False):  # a policy on compiled kernels (the framework's): load them after
        timer = threading.Timer(KERNEL_GRACE_S, kernels.request)  # its first tick, or now if states do not come
        timer.daemon = True
        timer.start()
    say(f"adapter: policy {policy}, LCM {url}; waiting for robot states")
    stats = run_loop("adapter", loop, duration_s, stop, lambda stats: stats.report())
    return EXIT_RUN_FAILED if stats is None else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="passthrough",
                        help="registered policy name (adapter.policy.policy_names()), e.g. passthrough, or your "
                             "own as module:factory (factory(config) returns the policy; docs/operating.md)")
    parser.add_argument("--policy-config", default=None, help="YAML mapping of the policy's options")
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML (e.g. config/real_robot.yaml)")
    parser.add_argument("--sync-operator", action="store_true",
                        help="lockstep: wait for the operator command stamped with the state's robot time")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--offline", type=pathlib.Path, default=None, metavar="LOG",
                        help="run the policy over this recorded LCM log instead of serving live (publishes nothing)")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="--offline output: LCM log, or NPZ when it ends in .npz (default LOG.offline.lcm)")
    parser.add_argument("--plot", type=pathlib.Path, default=None,
                        help="--offline plot of v, v_ss and the tape (default OUT.png)")
    add_realtime_arguments(parser, DEFAULT_RT_PRIORITY)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the adapter process."""
    args = build_parser().parse_args(argv)
    limit_native_threads()
    configure_logging("adapter")
    if args.offline is not None:
        return run_offline(log_path=args.offline, policy=args.policy, out_path=args.out, plot_path=args.plot,
                           policy_config=args.policy_config, profile=args.config)
    try:
        realtime = request_from_arguments(args.rt_priority, args.cpus)
    except RealtimeRefused as error:
        say(f"adapter: {error}")
        return EXIT_STARTUP_FAILED
    return run(policy=args.policy, lcm_url=args.lcm_url, policy_config=args.policy_config, profile=args.config,
               sync_operator=args.sync_operator, duration_s=args.duration, realtime=realtime)


if __name__ == "__main__":
    sys.exit(main())
