"""Where the robot -> adapter -> robot round trip goes: stage times of real-time two-process runs.

    python -m tools.bench.trace_roundtrip [--duration 10] [--repeats 2] [--variants default,rt] [--policy passthrough]
                                    [--mode realtime|lockstep]

Starts the adapter, an operator timeline and a real-time robot on a private ttl=0 URL, each
process under a thin wrapper (``--child``) that stamps ``time.perf_counter`` (CLOCK_MONOTONIC,
shared by the processes of one host) at fixed points of the unchanged code:

- robot: start and end of each ``publish_state`` call; entry of its wait after the tick; entry
  of ``tape_from_values`` (the LCM handler of the answer, after the bytes are unpacked);
- adapter: entry of the state decoder (its LCM handler); entry of ``_answer``; start and end of
  each ``publish_tape`` call.

Per answered state the stages between consecutive stamps are printed as medians, per variant.
Variants (robot and adapter options) alternate run by run, so host load hits them alike; the
last line gives each variant's round trip p50 and overruns per second from the robot's summary.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import pathlib
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

from common.stop_flag import SINGLE_THREAD_ENVIRONMENT

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
TIMELINE = str(REPO_ROOT / "config" / "timelines" / "forward_1ms.yaml")
STARTUP_TIMEOUT_S = 60.0
WALL_TIMEOUT_FACTOR = 10.0
ENVIRONMENT = {**os.environ, **SINGLE_THREAD_ENVIRONMENT}
MS_PER_S = 1000.0
RT = ("--rt-priority",)


@dataclass(frozen=True)
class Variant:
    """Options of the robot and adapter processes, and whether the adapter answers on its reference path."""

    robot: tuple[str, ...] = ()
    adapter: tuple[str, ...] = ()
    # the kept old path: ReferenceHistoryBuffer and encode_tape_message (adapter), the generated tape decoder (robot)
    reference_answer: bool = False


VARIANTS = {
    "default": Variant(),
    "reference": Variant(reference_answer=True),
    "rt": Variant(RT, RT),
    "rt_reference": Variant(RT, RT, reference_answer=True),
    "rt_pinned": Variant((*RT, "--cpus", "1"), (*RT, "--cpus", "0")),
    "rt_pinned_swapped": Variant((*RT, "--cpus", "0"), (*RT, "--cpus", "1")),
    "rt_pinned_reference": Variant((*RT, "--cpus", "1"), (*RT, "--cpus", "0"), reference_answer=True),
}
# (stage name, stamp it starts at, stamp it ends at)
STAGES = (
    ("robot publish call", "robot_publish_start", "robot_publish_end"),
    ("wire to adapter handler", "robot_publish_end", "adapter_state_handler"),
    ("adapter handler to answer", "adapter_state_handler", "adapter_answer_start"),
    ("answer to tape publish", "adapter_answer_start", "adapter_tape_publish_start"),
    ("  of which the observation", "adapter_answer_start", "adapter_observation_end"),
    ("  of which the policy call", "adapter_observation_end", "adapter_policy_end"),
    ("  of which the check and encoding", "adapter_policy_end", "adapter_tape_publish_start"),
    ("adapter publish call", "adapter_tape_publish_start", "adapter_tape_publish_end"),
    ("wire to robot handler", "adapter_tape_publish_end", "robot_tape_handler"),
    ("total (publish start to handler)", "robot_publish_start", "robot_tape_handler"),
)


# ---- the wrappers inside the child processes ---------------------------------------------------
def _stamp_robot(stamps: dict[str, dict[int, float]], reference_answer: bool) -> None:
    """Wrap the robot's publish, wait and tape conversion to record perf_counter stamps."""
    from robot_sim import lcm_bridge, robot_loop

    if reference_answer:
        lcm_bridge.TAPE_LAYOUT = _generated_decoder_only()
    publish, wait_until, tape_from_values = lcm_bridge.RobotLink.publish_state, robot_loop.RobotLoop._wait_until, \
        lcm_bridge.tape_from_values

    def publish_state(link, message):
        started = time.perf_counter()
        publish(link, message)
        if message.sequence not in stamps["robot_publish_end"]:
            stamps["robot_publish_start"][message.sequence] = started
            stamps["robot_publish_end"][message.sequence] = time.perf_counter()

    def wait(loop, monotonic_s):
        stamps["robot_wait_start"][loop._now_us // loop.dt_us] = time.perf_counter()
        return wait_until(loop, monotonic_s)

    def converted(values):
        stamps["robot_tape_handler"].setdefault(int(values[2]), time.perf_counter())  # answers_sequence
        return tape_from_values(values)

    lcm_bridge.RobotLink.publish_state, robot_loop.RobotLoop._wait_until = publish_state, wait
    lcm_bridge.tape_from_values = converted  # looked up when RobotLink subscribes


def _generated_decoder_only():
    """A tape layout whose fast path always declines, so every tape goes through the generated decoder."""
    from robot_sim.lcm_bridge import TapeLayout

    class GeneratedDecoderOnly(TapeLayout):
        def unpack(self, data: bytes) -> None:
            return None

    return GeneratedDecoderOnly()


def _stamp_adapter(stamps: dict[str, dict[int, float]], reference_answer: bool) -> None:
    """Wrap the adapter's state decoder, answer and tape publish to record perf_counter stamps."""
    from adapter import adapter_loop, answering, lcm_bridge
    from lcm_types.cheetah_lcm import command_tape_t

    if reference_answer:
        adapter_loop.HistoryBuffer, adapter_loop.encode_tape = answering.ReferenceHistoryBuffer, \
            lcm_bridge.encode_tape_message

    state_from_values, answer, publish = lcm_bridge.state_from_values, adapter_loop.AdapterLoop._answer, \
        lcm_bridge.AdapterLink.publish_tape
    sequence_index = lcm_bridge.STATE_LAYOUT.fields["sequence"]

    def decode(values):
        stamps["adapter_state_handler"].setdefault(int(values[sequence_index]), time.perf_counter())
        return state_from_values(values)

    observation, checked = adapter_loop.AdapterLoop._observation, adapter_loop.AdapterLoop._checked
    answering_now: list[int] = [-1]  # the sequence being answered

    def answered(loop, sample, *args, **kwargs):
        stamps["adapter_answer_start"].setdefault(sample.sequence, time.perf_counter())
        answering_now[0] = sample.sequence
        return answer(loop, sample, *args, **kwargs)

    def observed(loop, sample):
        result = observation(loop, sample)
        stamps["adapter_observation_end"].setdefault(sample.sequence, time.perf_counter())
        return result

    def check(loop, output):
        stamps["adapter_policy_end"].setdefault(answering_now[0], time.perf_counter())
        return checked(loop, output)

    def publish_tape(link, data):
        started = time.perf_counter()
        publish(link, data)
        ended = time.perf_counter()
        sequence = int(command_tape_t.decode(data).answers_sequence)
        if sequence not in stamps["adapter_tape_publish_end"]:
            stamps["adapter_tape_publish_start"][sequence], stamps["adapter_tape_publish_end"][sequence] = \
                started, ended

    lcm_bridge.state_from_values = decode  # looked up when AdapterLink subscribes
    adapter_loop.AdapterLoop._answer, lcm_bridge.AdapterLink.publish_tape = answered, publish_tape
    adapter_loop.AdapterLoop._observation, adapter_loop.AdapterLoop._checked = observed, check


def child_main(role: str, stamps_path: str, argv: list[str], reference_answer: bool = False) -> int:
    """Run the robot or adapter process's own ``main`` with stamps, written to ``stamps_path`` at exit."""
    stamps: dict[str, dict[int, float]] = {name: {} for _, start, end in STAGES for name in (start, end)}
    stamps["robot_wait_start"] = {}
    atexit.register(lambda: pathlib.Path(stamps_path).write_text(json.dumps(stamps)))
    if role == "robot":
        _stamp_robot(stamps, reference_answer)
        from robot_sim.robot_process import main
    else:
        _stamp_adapter(stamps, reference_answer)
        from adapter.adapter_process import main
    return main(argv)


# ---- the parent: runs, stages, variants --------------------------------------------------------
def stage_times_ms(stamps: dict[str, dict[str, float]]) -> dict[str, list[float]]:
    """Per stage, the times of the states that have every stamp, ms (JSON keys are strings)."""
    complete = set.intersection(*(set(stamps[name]) for _, start, end in STAGES for name in (start, end)))
    times = {name: [(stamps[end][key] - stamps[start][key]) * MS_PER_S for key in sorted(complete, key=int)]
             for name, start, end in STAGES}
    busy = [key for key in complete if key in stamps["robot_wait_start"]
            and stamps["robot_tape_handler"][key] < stamps["robot_wait_start"][key]]
    times["robot still in its tick when the tape came (count)"] = [float(len(busy))]
    return times


def _traced(role: str, stamps_path: str, module_args: list[str], reference_answer: bool = False) -> list[str]:
    """argv of a child process under the stamping wrapper."""
    from tools.operate.process_group import python_module

    return python_module("tools.bench.trace_roundtrip", "--child", role, "--stamps", stamps_path,
                         *(["--reference-answer"] if reference_answer else []), "--", *module_args)


def traced_run(duration_s: float, variant: Variant, policy: str = "passthrough", seed: int = 0,
               mode: str = "realtime") -> tuple[dict[str, Any], dict[str, list[float]]]:
    """One run with stamps (robot clock ``mode``); returns (robot summary, stage times)."""
    from robot_sim.robot_loop_stats import parse_summary
    from tools.bench.bench_lcm import _private_url as private_url
    from tools.operate.process_group import ProcessGroup, python_module, wait_for_line

    url = private_url()
    with tempfile.TemporaryDirectory() as folder, ProcessGroup(cwd=REPO_ROOT, env=ENVIRONMENT) as group:
        paths = {role: str(pathlib.Path(folder) / f"{role}.json") for role in ("robot", "adapter")}
        adapter = group.start("adapter", _traced("adapter", paths["adapter"], [
            "--lcm-url", url, "--policy", policy, *variant.adapter], variant.reference_answer))
        group.start("operator", python_module("tools.operate.operator_timeline", "--lcm-url", url, "--timeline", TIMELINE))
        if not wait_for_line(adapter, "waiting for robot states", STARTUP_TIMEOUT_S):
            raise RuntimeError(f"adapter did not start:\n{adapter.output[-2000:]}")
        robot = group.start("robot", _traced("robot", paths["robot"], [
            "--lcm-url", url, "--mode", mode, "--duration", str(duration_s), "--seed", str(seed),
            *variant.robot], variant.reference_answer))
        code = robot.wait(STARTUP_TIMEOUT_S + WALL_TIMEOUT_FACTOR * duration_s)
        group.stop_all()
        summary = parse_summary(robot.output)
        if code != 0 or summary is None or not all(pathlib.Path(path).exists() for path in paths.values()):
            raise RuntimeError(f"traced run failed (status {code}):\n{robot.output[-2000:]}\n{adapter.output[-2000:]}")
        stamps = {**json.loads(pathlib.Path(paths["robot"]).read_text()),
                  **{name: values for name, values in json.loads(pathlib.Path(paths["adapter"]).read_text()).items()
                     if name.startswith("adapter")}}
    return summary, stage_times_ms(stamps)


def run(duration_s: float = 10.0, repeats: int = 2, variants: tuple[str, ...] = ("default",),
        policy: str = "passthrough", mode: str = "realtime") -> dict[str, dict[str, float]]:
    """Alternate the variants ``repeats`` times; per variant, stage medians and the robot's figures."""
    pooled: dict[str, dict[str, list[float]]] = {name: {} for name in variants}
    figures: dict[str, dict[str, list[float]]] = {name: {"roundtrip_ms_p50": [], "overruns_per_s": []}
                                                  for name in variants}
    for _ in range(repeats):
        for name in variants:
            summary, times = traced_run(duration_s, VARIANTS[name], policy=policy, mode=mode)
            for stage, values in times.items():
                pooled[name].setdefault(stage, []).extend(values)
            figures[name]["roundtrip_ms_p50"].append(summary["roundtrip_ms_p50"])
            figures[name]["overruns_per_s"].append(summary["overruns"] / summary["robot_time_s"])
    return {name: {**{stage: round(statistics.median(values) if not stage.endswith("(count)") else sum(values), 4)
                      for stage, values in pooled[name].items()},
                   **{f"run {key} (median of runs)": round(statistics.median(values), 4)
                      for key, values in figures[name].items()},
                   "runs": repeats}
            for name in variants}


def main(argv: list[str] | None = None) -> int:
    """Parse arguments; run the traced variants (or, with ``--child``, be one traced process)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="robot time of each real-time run, s")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each variant (alternating)")
    parser.add_argument("--variants", default="default", help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--policy", default="passthrough")
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime",
                        help="the robot's clock mode (lockstep: no wait stamps, so no 'still in its tick' count)")
    parser.add_argument("--child", choices=("robot", "adapter"), default=None, help=argparse.SUPPRESS)
    parser.add_argument("--stamps", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--reference-answer", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("child_args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child_main(args.child, args.stamps, [arg for arg in args.child_args if arg != "--"],
                          args.reference_answer)
    variants = tuple(name.strip() for name in args.variants.split(",") if name.strip())
    unknown = [name for name in variants if name not in VARIANTS]
    if unknown or not variants:
        parser.error(f"unknown variant(s) {unknown}; choose from {', '.join(VARIANTS)}")
    results = run(args.duration, args.repeats, variants, args.policy, args.mode)
    for name, stages in results.items():
        print(f"== {name}")
        for stage, value in stages.items():
            print(f"  {stage:52s} {value}")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
