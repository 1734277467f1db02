"""LCM benchmarks with the real adapter (`mpc+finetune`): lockstep speed, round trip, and start to first tape.

    python -m tools.bench.bench_adapter_lcm [--lockstep-s 10] [--runs 3] [--realtime-s 20] [--starts 5]

``run()`` returns
- ``lockstep_realtime_factor_mpc``: robot, the default `mpc+finetune` adapter and the timeline in lockstep
  (tools.bench.bench_lcm's run with the adapter's policy changed), median of ``runs``; the same with the
  old tick (``compiled: false, mpc: {solver: osqp}``) in alternation with it gives
  ``lockstep_speedup_mpc_over_old_tick``;
- ``lcm_roundtrip_ms_p50_mpc``: state published to answering tape received, real-time mode, the same adapter;
- ``adapter_first_tape_s``: from starting an adapter process to the first robot state that plays one of its
  tapes, under a robot already walking in real time, median of ``starts`` adapter starts (each stopped
  once its kernels are loaded; the next starts after the robot has let the last tape run out).
Both runs use the headline scheduling of bench_lcm (SCHED_FIFO where the host allows it).
``lockstep_against_commit()`` gives the first two with an earlier commit's checkout (``BASE_COMMIT``, the
exchange before its own work; unpacked and warmed once under ``out/bench_checkouts``) in alternation: the same
keys ending ``_base``, ``lockstep_speedup_mpc_over_base`` and ``lcm_roundtrip_ratio_mpc_base_over_new``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import lcm

from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t
from lcm_types.receiving import handle_pending
from tools.bench import bench_lcm
from tools.operate.process_group import ProcessGroup, python_module, wait_for_line
from tools.operate.warm_caches import warm

POLICY = ("--policy", "mpc+finetune")
OLD_TICK_CONFIG = "compiled: false\nmpc: {solver: osqp}\n"  # the tick before the compiled kernels and daqp
NO_TAPE = -1
TAPE_GAP_S = 0.5  # the robot plays no tape for this long before the next adapter starts
FIRST_TAPE_TIMEOUT_S = 30.0
ROBOT_RUN_S = 600.0  # robot time of the real-time robot under the starts (stopped when they are done)
BEFORE_COMMIT = "709676e"  # the adapter before the compiled tick, daqp and the torch-free start (issue 18)
BASE_COMMIT = "d52989e"  # the lockstep exchange before its own work (issue 18, item 2): the base of lockstep_against
CHECKOUTS = bench_lcm.REPO_ROOT / "out" / "bench_checkouts"  # earlier commits unpacked for comparison (not in git)


def _scheduling() -> tuple[tuple[tuple[str, ...], tuple[str, ...]], str]:
    """The headline scheduling of bench_lcm and its description."""
    refusal = bench_lcm.realtime_refusal()
    if refusal:
        return bench_lcm.ORDINARY_SCHEDULING, f"ordinary scheduler; real-time scheduling {refusal}"
    return bench_lcm.REALTIME_SCHEDULING, "SCHED_FIFO robot and adapter, one CPU each (as bench_lcm)"


def lockstep_and_roundtrip(runs: int, lockstep_s: float, realtime_s: float, seed: int = 0) -> dict[str, Any]:
    """Lockstep factor (new and old tick alternating) and real-time round trip with `mpc+finetune`."""
    scheduling, described = _scheduling()
    with tempfile.TemporaryDirectory() as folder:
        old_config = pathlib.Path(folder) / "old_tick.yaml"
        old_config.write_text(OLD_TICK_CONFIG)
        old_args = (*POLICY, "--policy-config", str(old_config))
        new, old = [], []
        for _ in range(runs):
            new.append(bench_lcm._two_process_run("lockstep", lockstep_s, seed, scheduling, POLICY))
            old.append(bench_lcm._two_process_run("lockstep", lockstep_s, seed, scheduling, old_args))
    realtime = bench_lcm._two_process_run("realtime", realtime_s, seed, scheduling, POLICY)
    factor = statistics.median(robot["realtime_factor"] for robot, _ in new)
    old_factor = statistics.median(robot["realtime_factor"] for robot, _ in old)
    return {
        "lockstep_realtime_factor_mpc": round(factor, 3),
        "lockstep_realtime_factor_mpc_old_tick": round(old_factor, 3),
        "lockstep_speedup_mpc_over_old_tick": round(factor / old_factor, 2),
        "lockstep_adapter_tick_ms_p50_mpc": round(statistics.median(a["tick_ms_p50"] for _, a in new), 3),
        "lockstep_runs_mpc": runs,
        "lockstep_misses_mpc": sum(robot["misses"] for robot, _ in new),
        "lcm_roundtrip_ms_p50_mpc": realtime[0]["roundtrip_ms_p50"],
        "lcm_roundtrip_ms_p99_mpc": realtime[0]["roundtrip_ms_p99"],
        "realtime_adapter_tick_ms_p50_mpc": realtime[1]["tick_ms_p50"],
        "adapter_lcm_scheduling": described,
    }


def lockstep_against(old_root: str, runs: int = 3, lockstep_s: float = 10.0, realtime_s: float = 20.0,
                     seed: int = 0) -> dict[str, Any]:
    """The lockstep factor and the real-time round trip with `mpc+finetune`, of this checkout and of the one at
    ``old_root``, their runs alternating (the same processes and scheduling, all three from each checkout)."""
    scheduling, described = _scheduling()
    roots = {"": bench_lcm.REPO_ROOT, "_base": old_root}
    lockstep: dict[str, list] = {key: [] for key in roots}
    realtime: dict[str, tuple] = {}
    for _ in range(runs):
        for key, root in roots.items():
            lockstep[key].append(bench_lcm._two_process_run("lockstep", lockstep_s, seed, scheduling, POLICY, root))
    for key, root in roots.items():
        realtime[key] = bench_lcm._two_process_run("realtime", realtime_s, seed, scheduling, POLICY, root)
    figures: dict[str, Any] = {}
    for key in roots:
        factors = [robot["realtime_factor"] for robot, _ in lockstep[key]]
        figures.update({
            f"lockstep_realtime_factor_mpc{key}": round(statistics.median(factors), 3),
            f"lockstep_realtime_factor_mpc_range{key}": [min(factors), max(factors)],
            f"lockstep_adapter_tick_ms_p50_mpc{key}": round(statistics.median(a["tick_ms_p50"]
                                                                              for _, a in lockstep[key]), 3),
            f"lockstep_misses_mpc{key}": sum(robot["misses"] for robot, _ in lockstep[key]),
            f"lcm_roundtrip_ms_p50_mpc{key}": realtime[key][0]["roundtrip_ms_p50"],
            f"lcm_roundtrip_ms_p99_mpc{key}": realtime[key][0]["roundtrip_ms_p99"],
            f"realtime_adapter_tick_ms_p50_mpc{key}": realtime[key][1]["tick_ms_p50"],
        })
    figures["lockstep_speedup_mpc_over_base"] = round(figures["lockstep_realtime_factor_mpc"]
                                                      / figures["lockstep_realtime_factor_mpc_base"], 2)
    figures["lcm_roundtrip_ratio_mpc_base_over_new"] = round(figures["lcm_roundtrip_ms_p50_mpc_base"]
                                                             / figures["lcm_roundtrip_ms_p50_mpc"], 2)
    figures.update({"lockstep_runs_mpc": runs, "adapter_lcm_scheduling": described})
    return figures


def warm_checkout(root: str) -> None:
    """Compile a fresh checkout's numba caches (robot and adapter kernels) once, untimed, before it is measured."""
    warm(root)


def kept_checkout(commit: str) -> str:
    """``commit``'s files under ``CHECKOUTS`` with warm caches, unpacked and warmed once and reused after."""
    folder = CHECKOUTS / commit
    unpacked, warmed = folder / ".unpacked", folder / ".warmed"
    if not unpacked.exists():
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        old_checkout(commit, str(folder))
        unpacked.write_text(commit + "\n")
    if not warmed.exists():  # a warm-up cut short keeps the caches it wrote: the next call goes on from there
        warm_checkout(str(folder))
        warmed.write_text(commit + "\n")
    return str(folder)


def lockstep_against_commit(commit: str = BASE_COMMIT) -> dict[str, Any]:
    """``lockstep_against`` the checkout of ``commit`` (``kept_checkout``: git archive, caches warmed, kept)."""
    return {**lockstep_against(kept_checkout(commit)), "lockstep_base_commit": commit,
            "lockstep_commit": _head_commit()}


def _head_commit() -> str:
    """This checkout's commit, marked ``+changes`` when its tracked files differ from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=bench_lcm.REPO_ROOT, capture_output=True, text=True,
                              timeout=60).stdout.strip()
    return git("rev-parse", "--short", "HEAD") + ("+changes" if git("status", "--porcelain", "-uno") else "")


class _TapeWatch:
    """Robot states on a handle: the time the robot last played no tape, and the first time it plays one."""

    def __init__(self, handle: lcm.LCM):
        self.playing_since: float | None = None
        self.idle_since: float | None = None
        self.walking = False
        handle.subscribe(channels.ADAPTER_STATE, self._state)

    def _state(self, _channel: str, data: bytes) -> None:
        """Note when a tape starts or stops being played, and whether the robot walks."""
        state = robot_state_t.decode(data)
        playing, now = state.tape_sequence != NO_TAPE, time.monotonic()
        self.walking = state.status == robot_state_t.STATUS_OK
        if playing and self.playing_since is None:
            self.playing_since, self.idle_since = now, None
        elif not playing and self.idle_since is None:
            self.idle_since, self.playing_since = now, None


def _wait(handle: lcm.LCM, until, timeout_s: float) -> bool:
    """Handle messages until ``until()`` holds or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if until():
            return True
        handle_pending(handle, 0.01)
    return until()


def first_tape_times(starts: int, seed: int = 0, old_root: str | None = None) -> dict[str, list[float]]:
    """Seconds from each adapter start to the robot's first state playing one of its tapes.

    With ``old_root`` (a checkout of an earlier commit) its adapter starts in alternation with this
    one's, under the same robot: key "old" beside "new".
    """
    scheduling, _ = _scheduling()
    (robot_options, adapter_options), url = scheduling, bench_lcm._private_url()
    handle, roots = lcm.LCM(url), {"new": str(bench_lcm.REPO_ROOT), **({"old": old_root} if old_root else {})}
    watch, times = _TapeWatch(handle), {name: [] for name in roots}
    with ProcessGroup(cwd=bench_lcm.REPO_ROOT, env=bench_lcm.ENVIRONMENT) as group:
        group.start("operator", python_module("tools.operate.operator_timeline", "--lcm-url", url, "--timeline",
                                              bench_lcm.TIMELINE))
        group.start("robot", python_module("robot_sim.robot_process", "--lcm-url", url, "--mode", "realtime",
                                           "--duration", str(ROBOT_RUN_S), "--seed", str(seed), *robot_options))
        if not _wait(handle, lambda: watch.walking, bench_lcm.STARTUP_TIMEOUT_S):  # stood up: it plays tapes
            raise bench_lcm.BenchError("the robot did not start walking")
        for start in range(starts):
            for name, root in roots.items():
                times[name].append(_one_start(ProcessGroup(cwd=root, env=bench_lcm.ENVIRONMENT), handle, watch,
                                              url, adapter_options, name != "old"))
    return times


def _one_start(group: ProcessGroup, handle: lcm.LCM, watch: _TapeWatch, url: str, adapter_options: tuple[str, ...],
               background_kernels: bool) -> float:
    """Start one adapter (in ``group``'s folder), time its first played tape, let it finish starting, stop it."""
    _wait(handle, lambda: watch.idle_since is not None and time.monotonic() - watch.idle_since > TAPE_GAP_S,
          bench_lcm.STARTUP_TIMEOUT_S)
    with group:
        started = time.monotonic()
        adapter = group.start("adapter", python_module("adapter.adapter_process", "--lcm-url", url,
                                                       *adapter_options, *POLICY))
        if not _wait(handle, lambda: watch.playing_since is not None, FIRST_TAPE_TIMEOUT_S):
            raise bench_lcm.BenchError(f"no tape played within {FIRST_TAPE_TIMEOUT_S} s:\n{adapter.output[-2000:]}")
        first = watch.playing_since - started
        if background_kernels:
            wait_for_line(adapter, "compiled kernels loaded", 10.0)  # its whole start-up, before it is stopped
        adapter.stop()
    return first


def first_tape_figures(starts: int, old_root: str | None = None) -> dict[str, Any]:
    """``adapter_first_tape_s`` (median), its worst start, and with ``old_root`` the old checkout's beside it."""
    times = first_tape_times(starts, old_root=old_root)
    figures = {"adapter_first_tape_s": round(statistics.median(times["new"]), 3),
               "adapter_first_tape_s_max": round(max(times["new"]), 3), "adapter_starts": len(times["new"])}
    if "old" in times:
        figures["adapter_first_tape_s_old"] = round(statistics.median(times["old"]), 3)
        figures["adapter_first_tape_speedup"] = round(figures["adapter_first_tape_s_old"]
                                                      / figures["adapter_first_tape_s"], 2)
    return figures


def run(runs: int = 3, lockstep_s: float = 10.0, realtime_s: float = 20.0, starts: int = 5,
        old_root: str | None = None) -> dict[str, Any]:
    """Every figure of this module."""
    return {**lockstep_and_roundtrip(runs, lockstep_s, realtime_s), **first_tape_figures(starts, old_root)}


def old_checkout(commit: str, folder: str) -> str:
    """``commit``'s files in ``folder`` (git archive: no work tree or ref is touched); returns the folder."""
    archive = subprocess.run(["git", "archive", commit], cwd=bench_lcm.REPO_ROOT, capture_output=True, check=True,
                             timeout=120).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True, timeout=120)
    return folder


def run_with_old_adapter(commit: str = BEFORE_COMMIT) -> dict[str, Any]:
    """``run()`` with the adapter of ``commit`` starting in alternation with this one's (``adapter_first_tape_s_old``)."""
    with tempfile.TemporaryDirectory() as folder:
        return run(old_root=old_checkout(commit, folder))


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print the figures as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-s", type=float, default=10.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--realtime-s", type=float, default=20.0)
    parser.add_argument("--starts", type=int, default=5)
    parser.add_argument("--first-tape-only", action="store_true", help="only adapter_first_tape_s")
    parser.add_argument("--old-root", default=None,
                        help="a checkout of an earlier commit whose adapter starts in alternation (e.g. git archive)")
    parser.add_argument("--against-root", default=None, metavar="DIR",
                        help="only the lockstep factor and round trip, alternating with the checkout in DIR "
                             "(lockstep_against; the section lockstep_against_commit unpacks BASE_COMMIT itself)")
    args = parser.parse_args(argv)
    try:
        if args.against_root:
            results: dict[str, Any] = lockstep_against(args.against_root, args.runs, args.lockstep_s, args.realtime_s)
        elif args.first_tape_only:
            results = first_tape_figures(args.starts, args.old_root)
        else:
            results = run(args.runs, args.lockstep_s, args.realtime_s, args.starts, args.old_root)
    except bench_lcm.BenchError as error:
        print(f"bench_adapter_lcm: {error}", file=sys.stderr)
        return 1
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
