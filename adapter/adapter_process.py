"""The adapter process: the laptop side, answering the robot's states with a policy's tapes.

    python -m adapter.adapter_process --policy passthrough [--policy-config FILE] [--lcm-url URL] \
        [--config PROFILE] [--sync-operator] [--duration WALL_S]

Listens to ``adapter_state`` and ``operator_command`` (never ``ground_truth``), publishes
``adapter_tape`` and ``adapter_status``. Runs until SIGINT/SIGTERM (or ``--duration`` seconds of
wall time), then prints a summary and a JSON line. Exit status: 0 after a clean stop, 2 start-up
failure (multicast, config, unknown policy), 3 error during the run.
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys

import yaml

from common.lcm_url import add_lcm_url_argument
from common.link_profile import load_profile
from common.process_main import (EXIT_OK, EXIT_RUN_FAILED, EXIT_STARTUP_FAILED, checked_url, installed_stop_flag,
                                 run_loop, say)
from common.stop_flag import limit_native_threads
from common.typed_config import ConfigError

PROFILE_SECTION = "adapter_process"


def _policy_config(path: str | None) -> dict:
    """The policy's config mapping from a YAML file, empty without one."""
    if path is None:
        return {}
    with open(path, encoding="utf-8") as handle:
        raw = yaml.safe_load(handle) or {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a policy config must be a mapping")
    return raw


def run(*, policy: str, lcm_url: str | None, policy_config: str | None = None, profile: str | None = None,
        sync_operator: bool = False, duration_s: float | None = None) -> int:
    """Build, self-test and serve; returns the exit status."""
    # numpy and the policies are imported here, after main() limited the native threads.
    from adapter.adapter_loop import AdapterLoop, AdapterLoopConfig
    from adapter.lcm_bridge import AdapterLink
    from adapter.policy import make_policy

    try:
        link_profile = load_profile(profile)
        config = link_profile.section(PROFILE_SECTION, AdapterLoopConfig)
        chosen = make_policy(policy, _policy_config(policy_config))
    except (ConfigError, OSError, ValueError, yaml.YAMLError) as error:
        say(f"adapter: configuration error: {error}")
        return EXIT_STARTUP_FAILED
    url = checked_url(lcm_url, link_profile.lcm_url, config.receive_buffer_bytes)
    if url is None:
        return EXIT_STARTUP_FAILED
    stop = installed_stop_flag()
    try:
        loop = AdapterLoop(chosen, functools.partial(AdapterLink, url), config, sync_operator=sync_operator,
                           stop_requested=stop, log=say, shield=stop.deferred)
    except ValueError as error:
        say(f"adapter: configuration error: {error}")
        return EXIT_STARTUP_FAILED
    say(f"adapter: policy {policy}, LCM {url}; waiting for robot states")
    stats = run_loop("adapter", loop, duration_s, stop, lambda stats: stats.report())
    return EXIT_RUN_FAILED if stats is None else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="passthrough",
                        help="registered policy name (adapter.policy.policy_names()), e.g. passthrough")
    parser.add_argument("--policy-config", default=None, help="YAML mapping of the policy's options")
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML (e.g. config/real_robot.yaml)")
    parser.add_argument("--sync-operator", action="store_true",
                        help="lockstep: wait for the operator command stamped with the state's robot time")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the adapter process."""
    args = build_parser().parse_args(argv)
    limit_native_threads()
    logging.basicConfig(level=logging.INFO, format="adapter: %(message)s")
    return run(policy=args.policy, lcm_url=args.lcm_url, policy_config=args.policy_config, profile=args.config,
               sync_operator=args.sync_operator, duration_s=args.duration)


if __name__ == "__main__":
    sys.exit(main())
