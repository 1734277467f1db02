"""The demo: the Figure 6 forward trot over LCM, without and with adaptation, as a video, a plot and numbers.

    python -m tools.paper.demo [--duration 24] [--seed 0] [--fps 20] [--out-dir out]

Runs ``tools.operate.launch`` twice in lockstep (robot, adapter, operator timeline as three LCM processes,
``config/timelines/forward_1ms.yaml``, kicks of ``config/scenarios/impulses_fig6.yaml`` at 5, 10, 15
and 20 s): once with the ``passthrough`` policy (the base controller alone) and once with ``mpc``
(the DMDc-MPC framework). Beside each run ``lcm-logger`` records the robot's ``ground_truth``
(``--ground-truth``) and ``adapter_state``; the logs stay in the output directory
(``demo_without.lcmlog``, ``demo_with.lcmlog``). Where the OS grants real-time scheduling the
launches run with ``--realtime-scheduling`` (robot, adapter and timeline under SCHED_FIFO) and
lcm-logger under SCHED_FIFO below them, so it keeps every message of the faster runs; lockstep makes
the runs the same either way, only their wall time differs (``--no-rt``: the ordinary scheduler).
From the logs it writes ``demo.mp4`` (the two
runs side by side, ``tools.operate.render``), ``demo.png`` (the lateral error with the kicks marked) and
prints two summary lines and a last line of JSON. The post-kick error is
``tools.pipeline.impulse_protocol.kick_response``'s: mean |true v_y - commanded v_y| over the 2 s after each kick,
averaged over the kicks.
Exit status: 0 when both runs completed and scored, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import sys
import time

import numpy as np

from common.stop_flag import SINGLE_THREAD_ENVIRONMENT
from lcm_types import channels
from tools.operate.gen_lcm_types import LCM_WHEEL_ROOT
from tools.operate.process_group import ProcessGroup, python_module
from tools.operate.render import render
from tools.operate.trajectory import Trajectory, read_log_trajectory, scenario_kicks
from common.lcm_url import private_udpm_url

# tools.paper.experiments (kick times, kick_response) and robot_sim import mujoco, which reads MUJOCO_GL
# once: they are imported inside the functions, after main() has chosen the offscreen backend.

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = "config/scenarios/impulses_fig6.yaml"
TIMELINE = "config/timelines/forward_1ms.yaml"
RUNS = (("without", "passthrough", "without adaptation (passthrough)"),
        ("with", "mpc", "with adaptation (DMDc-MPC)"))  # (label, policy, caption)
DEFAULT_DURATION_S = 24.0  # the last kick at 20 s and its 2 s window
DEFAULT_FPS = 20
LOGGED_CHANNELS = f"{channels.GROUND_TRUTH}|{channels.ADAPTER_STATE}"
LOGGER_RECEIVE_BUFFER_BYTES = 4_194_304  # Linux caps it at net.core.rmem_max (4 MB here)
LOGGER_START_S = 1.0  # lcm-logger subscribes well within this
WALL_TIMEOUT_S = 120.0  # start-up allowance of one launch, on top of WALL_PER_ROBOT_S per robot second
WALL_PER_ROBOT_S = 10.0
LATERAL = 2  # [wz, vx, vy]


def demo_url() -> str:
    """A private ttl=0 multicast URL (a random port), so the two runs and other traffic never mix."""
    return private_udpm_url()


def realtime_refusal() -> str | None:
    """Why the OS will not give these runs real-time scheduling, or None when it will."""
    from common.realtime import ROBOT_RT_PRIORITY, RealtimeRefused, request_from_arguments

    try:
        request_from_arguments(ROBOT_RT_PRIORITY, None)
    except RealtimeRefused as error:
        return str(error)
    return None


def record_run(*, policy: str, duration_s: float, seed: int, log_path: pathlib.Path,
               output_path: pathlib.Path, realtime: bool = False) -> int:
    """One lockstep launch with ground truth, recorded by lcm-logger; returns the launch's exit status.

    ``realtime``: the launch with ``--realtime-scheduling`` and lcm-logger under SCHED_FIFO below it.
    """
    from common.realtime import LOGGER_RT_PRIORITY, fifo_for_process

    url = demo_url()
    logger_argv = [str(LCM_WHEEL_ROOT / "bin" / "lcm-logger"), f"--lcm-url={url}&recv_buf_size="
                   f"{LOGGER_RECEIVE_BUFFER_BYTES}", f"--channel={LOGGED_CHANNELS}", "--force", "--quiet",
                   str(log_path)]
    launch_argv = python_module("tools.operate.launch", "--lcm-url", url, "--timeline", TIMELINE, "--scenario", SCENARIO,
                                "--mode", "lockstep", "--duration", str(duration_s), "--policy", policy,
                                "--seed", str(seed), "--ground-truth",
                                *(["--realtime-scheduling"] if realtime else []))
    with ProcessGroup(cwd=REPO_ROOT, env={**os.environ, **SINGLE_THREAD_ENVIRONMENT}) as group:
        logger = group.start("lcm-logger", logger_argv)
        time.sleep(LOGGER_START_S)  # subscribed, its threads started: they all get the priority
        if realtime:
            fifo_for_process(logger.process.pid, LOGGER_RT_PRIORITY)
        launch = group.start("launch", launch_argv)
        code = launch.wait(WALL_TIMEOUT_S + WALL_PER_ROBOT_S * duration_s)
        if code is None:
            launch.stop()
        logger.process.send_signal(signal.SIGINT)  # lcm-logger flushes and closes the log on SIGINT
        logger.wait(10.0)
    output_path.write_text(launch.output + "\n")
    return -1 if code is None else code


def coverage_line(samples: int, duration_s: float) -> str:
    """How many of the robot's ground-truth ticks the log holds (UDP can drop some on a loaded host)."""
    from common.timing import ROBOT_RATE_HZ

    expected = round(duration_s * ROBOT_RATE_HZ)
    note = "" if samples >= expected else "; the missing ticks are left out of the scores (lcm-logger dropped them)"
    return f"{samples} of {expected} ground-truth ticks logged{note}"


def scoring_arrays(trajectory: Trajectory, lateral_velocity: np.ndarray) -> dict[str, np.ndarray]:
    """``kick_response``'s inputs: time, true lateral body velocity and commanded v_y per sample."""
    return {"time_s": trajectory.time_s, "true_vy": lateral_velocity, "u_vy": trajectory.command[:, LATERAL]}


def true_lateral_velocity(log_path: pathlib.Path) -> np.ndarray:
    """``ground_truth.velocity_body`` y of a log, in the trajectory's (time) order."""
    from tools.operate.log_to_arrays import channel_arrays, read_log

    logs, first_utime = read_log(log_path, {channels.GROUND_TRUTH})
    arrays = channel_arrays(logs[channels.GROUND_TRUTH], first_utime)
    return arrays["velocity_body"][np.argsort(arrays["utime"], kind="stable"), 1]


def summarise(without: dict[str, np.ndarray], with_adaptation: dict[str, np.ndarray]) -> dict:
    """Post-kick error of both runs (``kick_response`` "mean_avg", m/s) and the cut in percent."""
    from tools.pipeline.impulse_protocol import KICK_TIMES_S, RESPONSE_WINDOW_S, kick_response

    first_window = (KICK_TIMES_S[0], KICK_TIMES_S[0] + RESPONSE_WINDOW_S)
    for arrays in (without, with_adaptation):
        if not ((arrays["time_s"] >= first_window[0]) & (arrays["time_s"] < first_window[1])).any():
            raise ValueError(f"no kick window inside the runs (kicks at {KICK_TIMES_S} s); run at least "
                             f"{first_window[1]:g} s")
    responses = {"without": kick_response(without, "vy"), "with": kick_response(with_adaptation, "vy")}
    kicks = {label: len(response["mean"]) for label, response in responses.items()}
    before, after = responses["without"]["mean_avg"], responses["with"]["mean_avg"]
    return {"post_kick_error_without": before, "post_kick_error_with": after,
            "reduction_pct": 100.0 * (1.0 - after / before), "kicks_scored": min(kicks.values()),
            "per_kick_without": responses["without"]["mean"], "per_kick_with": responses["with"]["mean"]}


def summary_lines(summary: dict) -> list[str]:
    """The two summary lines and the JSON line."""
    from tools.pipeline.impulse_protocol import RESPONSE_WINDOW_S

    keys = ("post_kick_error_without", "post_kick_error_with", "reduction_pct")
    return [f"post-kick lateral error (mean |v_y - u_y| over {RESPONSE_WINDOW_S:g} s after each of "
            f"{summary['kicks_scored']} kicks): without adaptation {summary['post_kick_error_without']:.4f} m/s, "
            f"with adaptation {summary['post_kick_error_with']:.4f} m/s",
            f"adaptation cuts the post-kick error by {summary['reduction_pct']:.1f} %",
            json.dumps({key: round(float(summary[key]), 6) for key in keys})]


def plot(runs: dict[str, dict[str, np.ndarray]], captions: dict[str, str], path: pathlib.Path) -> None:
    """Lateral velocity and |v_y - u_y| of both runs against time, kicks and their windows marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from tools.pipeline.impulse_protocol import KICK_TIMES_S, RESPONSE_WINDOW_S

    figure, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    colours = {"without": "tab:red", "with": "tab:blue"}
    for label, arrays in runs.items():
        t = arrays["time_s"]
        top.plot(t, arrays["true_vy"], lw=0.8, color=colours[label], label=captions[label])
        bottom.plot(t, np.abs(arrays["true_vy"] - arrays["u_vy"]), lw=0.8, color=colours[label], label=captions[label])
    top.plot(t, arrays["u_vy"], "k--", lw=1.0, label="commanded v_y")
    for axis in (top, bottom):
        for kick in KICK_TIMES_S:
            axis.axvline(kick, color="black", lw=0.8, alpha=0.6)
            axis.axvspan(kick, kick + RESPONSE_WINDOW_S, color="grey", alpha=0.12)
        axis.grid(alpha=0.3)
    top.set_ylabel("true lateral v_y (m/s)")
    bottom.set_ylabel("|v_y - u_y| (m/s)")
    bottom.set_xlabel("robot time (s); kicks at the vertical lines, scored over the shaded 2 s")
    top.legend(loc="upper right", fontsize=8)
    figure.suptitle("Figure 6 forward trot over LCM: lateral kicks without and with adaptation")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)


def run(*, duration_s: float, seed: int, fps: float, out_dir: pathlib.Path, video: bool = True,
        realtime: bool = True) -> int:
    """Both runs, the video, the plot and the summary; returns the exit status."""
    out_dir.mkdir(parents=True, exist_ok=True)
    trajectories, scored, captions = {}, {}, {}
    refusal = realtime_refusal() if realtime else "not asked for (--no-rt)"
    print(f"demo: {'ordinary scheduler; real-time scheduling ' + refusal if refusal else 'real-time scheduling'}",
          flush=True)
    for label, policy, caption in RUNS:
        log_path = out_dir / f"demo_{label}.lcmlog"
        started = time.monotonic()
        code = record_run(policy=policy, duration_s=duration_s, seed=seed, log_path=log_path,
                          output_path=out_dir / f"demo_{label}.txt", realtime=refusal is None)
        print(f"demo: {caption}: launch exit status {code} after {time.monotonic() - started:.0f} s "
              f"(output in {out_dir / f'demo_{label}.txt'})", flush=True)
        if code != 0:
            print(f"demo: the run {label} adaptation failed; see {out_dir / f'demo_{label}.txt'}")
            return 1
        from robot_sim.scenario import load_scenario

        trajectories[label] = read_log_trajectory(log_path, scenario_kicks(load_scenario(SCENARIO)))
        scored[label] = scoring_arrays(trajectories[label], true_lateral_velocity(log_path))
        captions[label] = caption
        print(f"demo: {label}: {coverage_line(trajectories[label].time_s.size, duration_s)}", flush=True)
    summary = summarise(scored["without"], scored["with"])
    plot(scored, captions, out_dir / "demo.png")
    if video:
        started = time.monotonic()
        frames = render([trajectories[label] for label, _, _ in RUNS], out_dir / "demo.mp4",
                        [caption for _, _, caption in RUNS], fps=fps, scenario=SCENARIO)
        print(f"demo: wrote {out_dir / 'demo.mp4'} ({frames} frames, {time.monotonic() - started:.0f} s) and "
              f"{out_dir / 'demo.png'}", flush=True)
    for line in summary_lines(summary):
        print(line)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the demo."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; before anything imports mujoco
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, help="robot time per run, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS, help="video frames per second")
    parser.add_argument("--out-dir", type=pathlib.Path, default=REPO_ROOT / "out")
    parser.add_argument("--no-video", action="store_true", help="skip demo.mp4")
    parser.add_argument("--no-rt", action="store_true",
                        help="run the launches under the ordinary scheduler even where real-time scheduling is allowed")
    args = parser.parse_args(argv)
    from tools.pipeline.impulse_protocol import KICK_TIMES_S, RESPONSE_WINDOW_S

    if args.duration < KICK_TIMES_S[0] + RESPONSE_WINDOW_S:
        parser.error(f"--duration {args.duration:g} s ends before the first kick's window "
                     f"({KICK_TIMES_S[0] + RESPONSE_WINDOW_S:g} s)")
    return run(duration_s=args.duration, seed=args.seed, fps=args.fps, out_dir=args.out_dir, video=not args.no_video,
               realtime=not args.no_rt)


if __name__ == "__main__":
    sys.exit(main())
