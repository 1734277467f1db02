"""The robot process: the simulated Mini Cheetah on LCM, as the real robot would be.

    python -m robot_sim.robot_process --scenario config/scenarios/x.yaml --seed 0 --mode lockstep \
        [--duration SECONDS] [--lcm-url URL] [--config PROFILE] [--ground-truth] [--sync-operator] [--viewer] \
        [--rt-priority [N]] [--cpus LIST]

Stands the robot up, then publishes robot_state_t on ``adapter_state`` every control tick
(500 Hz of robot time) and listens to ``operator_command`` and ``adapter_tape``; ground truth goes
on ``ground_truth`` only with ``--ground-truth``. ``--viewer`` opens MuJoCo's viewer on the
simulation (needs a display; ``robot_sim/viewer.py``). ``--rt-priority`` runs the process under
SCHED_FIFO, as a real robot's controller runs (``common/realtime.py``), and ``--cpus`` pins it.
Prints a summary (and a JSON line) at the end. Exit status: 0 walked, 1 fell, 2 start-up failure
(multicast, config, real-time scheduling refused), 3 error during the run.
It runs until stopped unless ``--duration`` gives seconds of robot time (0 or inf: until stopped).
SIGINT and SIGTERM end the run cleanly after the current tick.
"""

from __future__ import annotations

import argparse
import functools
import sys
import traceback

from common.duration import add_duration_argument, describe
from common.lcm_url import add_lcm_url_argument
from common.link_profile import load_profile
from common.realtime import (ROBOT_RT_PRIORITY, RealtimeRefused, RealtimeRequest, add_realtime_arguments,
                             apply_realtime, request_from_arguments)
from common.process_main import (EXIT_FELL, EXIT_OK, EXIT_RUN_FAILED, EXIT_STARTUP_FAILED, checked_url,
                                 configure_logging, installed_stop_flag, run_loop, say)
from common.stop_flag import limit_native_threads
from common.typed_config import ConfigError

DEFAULT_RT_PRIORITY = ROBOT_RT_PRIORITY  # common.realtime: the robot above the adapter
MODES = ("realtime", "fast", "lockstep")  # names of lcm_bridge.ClockMode members, lower case
PROFILE_SECTION = "robot_process"


def run(*, scenario: str | None, seed: int, mode: str, duration_s: float | None, lcm_url: str | None,
        profile: str | None = None, ground_truth: bool = False, sync_operator: bool = False,
        viewer: bool = False, realtime: RealtimeRequest = RealtimeRequest()) -> int:
    """Build, self-test, stand up and run the robot (``duration_s`` None: until stopped); returns the exit status."""
    # numpy and the simulation are imported here, after main() limited the native threads.
    from robot_sim.lcm_bridge import ClockMode, RobotLink
    from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
    from robot_sim.scenario import load_scenario
    from robot_sim.simulation import build_simulation
    from robot_sim.viewer import viewed_link_factory

    if viewer and not _display_ok():  # before the slow build, so a missing display is said at once
        return EXIT_STARTUP_FAILED
    try:
        link_profile = load_profile(profile)
        loop_config = link_profile.section(PROFILE_SECTION, RobotLoopConfig)
        sim = build_simulation(load_scenario(scenario), seed)
    except (ConfigError, OSError) as error:
        say(f"robot: configuration error: {error}")
        return EXIT_STARTUP_FAILED
    except Exception:  # noqa: BLE001 - a simulation that cannot be built is a start-up failure, with its traceback
        say("robot: could not build the simulation:\n" + traceback.format_exc())
        return EXIT_STARTUP_FAILED
    clock_mode = ClockMode[mode.upper()]
    buffer = None if clock_mode is ClockMode.REALTIME else loop_config.receive_buffer_bytes
    url = checked_url(lcm_url, link_profile.lcm_url, buffer)
    if url is None:
        return EXIT_STARTUP_FAILED
    stop = installed_stop_flag()
    sim.reset()
    window = _open_viewer(sim) if viewer else None
    if viewer and window is None:
        return EXIT_STARTUP_FAILED
    link_factory = functools.partial(RobotLink, url)
    link_factory = link_factory if window is None else viewed_link_factory(link_factory, window)
    say(f"robot: stood up; {mode} mode, {describe(duration_s)}, seed {seed}, LCM {url}")
    loop = RobotLoop(sim, link_factory, clock_mode, loop_config, ground_truth=ground_truth,
                     sync_operator=sync_operator, stop_requested=stop, log=say, shield=stop.deferred)
    try:
        if not _scheduled(realtime, loop):
            return EXIT_STARTUP_FAILED
        stats = run_loop("robot", loop, duration_s, stop, lambda stats: stats.report(mode))
    finally:
        if window is not None:
            window.close()
    if stats is None:
        return EXIT_RUN_FAILED
    return EXIT_FELL if stats.fell else EXIT_OK


def _scheduled(realtime: RealtimeRequest, loop) -> bool:
    """Apply the requested real-time scheduling (after the link, so LCM's thread gets it too); says why not."""
    if not realtime.wanted:
        return True
    try:
        say(f"robot: {apply_realtime(realtime)}")
    except RealtimeRefused as error:
        say(f"robot: {error}")
        loop.link.close()
        return False
    return True


def _display_ok() -> bool:
    """Whether the viewer can open a window here; says why not."""
    from robot_sim.viewer import ViewerUnavailable, require_display

    try:
        require_display()
    except ViewerUnavailable as error:
        say(f"robot: {error}")
        return False
    return True


def _open_viewer(sim):
    """MuJoCo's viewer on the simulation, or None (said why) when there is no display."""
    from robot_sim.viewer import LiveViewer, ViewerUnavailable

    try:
        return LiveViewer(sim.plant.model, sim.plant.data)
    except ViewerUnavailable as error:
        say(f"robot: {error}")
        return None


def build_parser() -> argparse.ArgumentParser:
    """The command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=None, help="scenario YAML (default: the base configs)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", choices=MODES, default="realtime")
    add_duration_argument(parser)
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML (e.g. config/real_robot.yaml)")
    parser.add_argument("--ground-truth", action="store_true", help="also publish the ground_truth debug channel")
    parser.add_argument("--sync-operator", action="store_true",
                        help="lockstep: also wait for an operator command stamped with robot time")
    parser.add_argument("--viewer", action="store_true",
                        help="open MuJoCo's viewer on the simulation (needs a display; synced at 30 Hz of wall time)")
    add_realtime_arguments(parser, DEFAULT_RT_PRIORITY)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the robot process."""
    args = build_parser().parse_args(argv)
    limit_native_threads()
    configure_logging("robot")
    if args.rt_priority is not None and args.mode == "fast":
        say("robot: --rt-priority is for --mode realtime or lockstep: a fast-mode loop never sleeps, so under "
            "SCHED_FIFO it would hold a CPU to itself; leave --rt-priority out in fast mode")
        return EXIT_STARTUP_FAILED
    try:
        realtime = request_from_arguments(args.rt_priority, args.cpus)
    except RealtimeRefused as error:
        say(f"robot: {error}")
        return EXIT_STARTUP_FAILED
    return run(scenario=args.scenario, seed=args.seed, mode=args.mode, duration_s=args.duration,
               lcm_url=args.lcm_url, profile=args.config, ground_truth=args.ground_truth,
               sync_operator=args.sync_operator, viewer=args.viewer, realtime=realtime)


if __name__ == "__main__":
    sys.exit(main())
