"""Where an adapter tick's time goes: a cProfile of ``act`` and a timer split by part, over the bench's run.

    python -m tools.bench.tick_profile [--policy mpc+finetune] [--run-s 10] [--top 25] [--old-tick | --kernels]

Both run the bench's in-process closed loop (`tools.bench.bench_adapter`: shipped models, 1 m/s).
``profile_run`` enables cProfile only inside ``act`` and reports each part's cumulative share of
the profiled time (cProfile's own overhead inflates Python-heavy parts; the shares are what it
measures). ``timed_split`` wraps the parts' methods with wall-clock timers instead (no profiler),
so its medians are the per-part split the bench quotes. Parts are exclusive: a part nested in
another (the model update inside learning, the QP solve inside the MPC) is subtracted from it.
``--kernels`` times only the fused tick's compiled calls (``kernel_split``), by the thread's CPU time.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from collections.abc import Callable

from common.stop_flag import limit_native_threads

limit_native_threads()  # one BLAS thread, as in the adapter process; must precede the numpy import

import numpy as np  # noqa: E402

WARMUP_TICKS = 20  # as bench_adapter: after the histories have filled
OLD_TICK = {"compiled": False, "mpc": {"solver": "osqp"}}  # the tick before the compiled kernels and daqp (kept)
WARM_RUN_S = 4.0  # a first run of a throwaway policy loads every compiled kernel (numba's cache) before timing
# part -> (attribute path from the policy to the object, method name); a part the tick does not call reads 0
PART_METHODS: dict[str, tuple[str, str]] = {
    "mlp_step": ("mlp_step", "run"),  # input checks, the estimate, du_ss, the reference, the error (fused: one call)
    "mlp_estimate": ("mlp", "estimate"),  # the unfused step's MLP estimate
    "reference_inversion": ("mlp_step", "_reference"),  # the unfused step's inversion and estimate at u + du_ss
    "learning": ("", "_learn"),  # embedding, both RLS updates, the regressor's MLP pass (fused: with G and F)
    "mpc_set_model": ("mpc", "set_model"),  # the unfused tick's G and F after a model update
    "mpc": ("mpc", "solve_step"),  # the MPC's solve (fused: vectors, factor and warm start in one call)
    "qp_solve": ("mpc", "_solve_qp"),  # the unfused solve's QP
    "harm_guard": ("guard", "update"),
}
# (outer, inner) parts timed apart although nested: the inner's time is taken from the outer. Any other
# part called inside a part (the MLP evaluations of the inversion and of learning) counts as the outer.
NESTED = (("mlp_step", "mlp_estimate"), ("mlp_step", "reference_inversion"), ("learning", "mpc_set_model"),
          ("mpc", "qp_solve"))
# cProfile: (file suffix, function, caller or "" for any) whose cumulative time is each part; the first found
PROFILE_FUNCTIONS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "mlp_step": (("framework_mlp.py", "run", ""),),
    "mlp_estimate": (("mlp_finetune.py", "estimate", "run"),),
    "reference_inversion": (("framework_mlp.py", "_reference", ""),),
    "learning": (("framework_learning.py", "_learn", ""),),
    "mpc_set_model": (("dmdc_mpc.py", "set_model", "_learn_unfused"),),
    "mpc": (("dmdc_mpc.py", "solve_step", ""),),
    "qp_solve": (("dmdc_mpc.py", "_solve_qp", ""), ("osqp/interface.py", "solve", "solve")),  # old path: OSQP inline
    "harm_guard": (("harm_guard_fast.py", "update", "_tick"), ("harm_guard.py", "update", "_tick")),
    "act": (("framework_policy.py", "act", ""),),
}


def _closed_loop_run(policy, run_s: float) -> None:
    """The bench's run: default scenario, seed 0, 1 m/s forward, ``policy`` acting every 20 ms."""
    from robot_sim.scenario import load_scenario
    from robot_sim.simulation import build_simulation
    from tools.pipeline.closed_loop import constant_command, run_closed_loop

    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    run_closed_loop(sim, policy, constant_command([0.0, 1.0, 0.0]), run_s)


class _ProfiledPolicy:
    """A policy wrapper that runs cProfile only inside act (after the warm-up ticks)."""

    def __init__(self, policy, profiler: cProfile.Profile):
        self.policy, self.profiler, self.ticks = policy, profiler, 0

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        self.ticks += 1
        if self.ticks <= WARMUP_TICKS:
            return self.policy.act(observation)
        self.profiler.enable()
        try:
            return self.policy.act(observation)
        finally:
            self.profiler.disable()


def _cumulative(stats: pstats.Stats, suffix: str, name: str, caller: str) -> float:
    """Cumulative seconds of the functions ``name`` in files ending in ``suffix`` (called from ``caller`` if set)."""
    total = 0.0
    for (path, _, function), entry in stats.stats.items():
        if function != name or not path.endswith(suffix):
            continue
        total += entry[3] if not caller else sum(
            called[3] for (_, _, calling), called in entry[4].items() if calling == caller)
    return total


def profile_run(policy, run_s: float = 10.0, top: int = 25) -> dict:
    """cProfile of ``act`` over the bench's run: each part's share of act, and the top functions as text."""
    profiler = cProfile.Profile()
    _closed_loop_run(_ProfiledPolicy(policy, profiler), run_s)
    stats = pstats.Stats(profiler)
    seconds = {part: next((value for where in candidates if (value := _cumulative(stats, *where))), 0.0)
               for part, candidates in PROFILE_FUNCTIONS.items()}
    act = seconds.pop("act")
    exclusive = _exclusive(seconds)
    exclusive["other"] = act - sum(exclusive.values())
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(top)
    return {"act_s": act, "share": {part: value / act for part, value in exclusive.items()}, "top": text.getvalue()}


def _exclusive(totals: dict[str, float]) -> dict[str, float]:
    """Each part's time less the parts timed apart inside it (NESTED)."""
    out = dict(totals)
    for outer, inner in NESTED:
        out[outer] = out[outer] - totals[inner]
    return out


def _resolve(policy, path: str):
    """The object at a dotted attribute path from the policy ('' is the policy), None where there is none."""
    target = policy
    for name in filter(None, path.split(".")):
        target = getattr(target, name, None)
    return target


class _SplitTimer:
    """Wall-clock timers on the parts' methods (instance attributes shadow the class's), one row per tick."""

    def __init__(self, policy):
        self.policy, self.current, self.rows, self.ticks, self.stack = policy, {}, [], 0, []
        for part, (path, method) in PART_METHODS.items():
            target = _resolve(policy, path)
            if target is not None and hasattr(target, method):
                setattr(target, method, self._timed(part, getattr(target, method)))

    def _timed(self, part: str, function: Callable) -> Callable:
        """``function`` adding its wall time to this tick's ``part`` (exclusive of NESTED parts inside it)."""
        def timed(*args, **kwargs):
            if self.stack and (self.stack[-1], part) not in NESTED:
                return function(*args, **kwargs)  # counts as the part it is called from
            self.stack.append(part)
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                self.stack.pop()
                self.current[part] = self.current.get(part, 0.0) + elapsed
                if self.stack:
                    self.current[self.stack[-1]] = self.current.get(self.stack[-1], 0.0) - elapsed
        return timed

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        self.current = {}
        start = time.perf_counter()
        output = self.policy.act(observation)
        self.current["tick"] = time.perf_counter() - start
        self.ticks += 1
        if self.ticks > WARMUP_TICKS:
            self.rows.append(self.current)
        return output


def timed_split(policy, run_s: float = 10.0) -> dict[str, float]:
    """Median ms of each exclusive part and of the tick over the bench's run (timers, no profiler)."""
    timer = _SplitTimer(policy)
    _closed_loop_run(timer, run_s)
    names = [*PART_METHODS, "tick"]
    parts = {name: np.array([row.get(name, 0.0) for row in timer.rows]) for name in names}
    parts["other"] = parts["tick"] - sum(parts[name] for name in PART_METHODS)  # the tick's own Python, per tick
    return {name: float(np.median(values)) * 1e3 for name, values in parts.items()}


KERNEL_CALLS = {"tick": ("mlp_passes", "learn_step", "mpc_step"), "guard": ("guard_measures", "ramp_and_scale")}


def kernel_split(policy_name: str = "mpc+finetune", run_s: float = 10.0) -> dict[str, float]:
    """Median ms (the thread's CPU time) of each of the fused tick's compiled calls and of the tick, per tick."""
    from adapter import kernels
    from adapter.policy import make_policy

    loaded, spent = kernels.request(), {}
    modules = {"tick": loaded.tick, "guard": loaded.guard}
    originals = {(group, name): getattr(modules[group], name) for group, names in KERNEL_CALLS.items()
                 for name in names}

    def timed(name, function):
        def call(*args):
            start = time.thread_time()
            try:
                return function(*args)
            finally:
                spent.setdefault(name, []).append(time.thread_time() - start)
        return call

    policy = make_policy(policy_name)  # takes the modules' functions at each call, so the timers are seen
    try:
        for (group, name), function in originals.items():
            setattr(modules[group], name, timed(name, function))
        _closed_loop_run(_CpuTimed(policy, spent), run_s)
    finally:
        for (group, name), function in originals.items():
            setattr(modules[group], name, function)
    return {name: float(np.median(values[WARMUP_TICKS:])) * 1e3 for name, values in spent.items()}


class _CpuTimed:
    """A policy wrapper adding each act's thread CPU time to ``spent["tick"]``."""

    def __init__(self, policy, spent: dict):
        self.policy, self.spent = policy, spent

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        start = time.thread_time()
        output = self.policy.act(observation)
        self.spent.setdefault("tick", []).append(time.thread_time() - start)
        return output


def warm_up(policy_name: str = "mpc+finetune", config: dict | None = None) -> None:
    """Run a throwaway policy once so that kernels load (or compile) before anything is timed."""
    from adapter.policy import make_policy

    _closed_loop_run(make_policy(policy_name, config), WARM_RUN_S)


def run(policy_name: str = "mpc+finetune", run_s: float = 10.0, top: int = 25, config: dict | None = None) -> str:
    """The profile's report: shares by part, the timer split, the top functions."""
    from adapter.policy import make_policy

    warm_up(policy_name, config)
    profile = profile_run(make_policy(policy_name, config), run_s, top)
    split = timed_split(make_policy(policy_name, config), run_s)
    lines = [f"cProfile of act, {policy_name}, {run_s:g} s run: {profile['act_s'] * 1e3:.0f} ms profiled"]
    lines += [f"  {part:22s} {share * 100:5.1f} %" for part, share in profile["share"].items()]
    lines += ["timer split (median ms per tick, no profiler):"]
    lines += [f"  {part:22s} {value:7.3f}" for part, value in split.items()]
    return "\n".join(lines) + "\n" + profile["top"]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="mpc+finetune")
    parser.add_argument("--run-s", type=float, default=10.0)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--old-tick", action="store_true", help="profile the kept numpy/OSQP tick (the oracle)")
    parser.add_argument("--kernels", action="store_true", help="only time the fused tick's compiled calls (CPU time)")
    args = parser.parse_args(argv)
    if args.kernels:
        warm_up(args.policy)
        print("\n".join(f"{name:16s} {value:7.3f}" for name, value in kernel_split(args.policy, args.run_s).items()))
        return 0
    print(run(args.policy, args.run_s, args.top, OLD_TICK if args.old_tick else None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
