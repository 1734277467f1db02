"""Benchmarks of the offline pipeline and the adapter tick (sections of `make bench`).

`collect_episodes_per_min`: steady-state data collection on every core (10 s episodes, stand-up
included), from a collection of 25 episodes per core, workers' start-up included. `adapter_tick_ms_p50/p99`: one call of
the `mpc+finetune` policy (MLP, both filters, MPC) with the shipped models, timed inside an
in-process closed-loop run at 1 m/s, so the observations are real. The old tick (numpy, OSQP:
``compiled: false, mpc: {solver: osqp}``) runs in the same run on a second simulation, in
alternating blocks, so `adapter_tick_speedup` (old median over new) compares like with like on this
shared machine; `adapter_tick_cpu_*` are the same from the thread's CPU time in each tick (a loaded host
preempts a long tick more often than a short one, which its wall time counts); `adapter_tick_split_*_ms`
are the medians of each part (tools.bench.tick_profile).
`adapter_mpc_solve_ms_p50_<solver>`: set-up of a new G and solve of each QP recorded from the
figure-like runs (tools.bench.adapter_qp_problems), the solvers taking turns problem by problem.
"""

from __future__ import annotations

import os
import time

import numpy as np

from adapter.mpc_solvers import SOLVERS
from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.bench import adapter_qp_problems, tick_profile
from tools.pipeline import steady_state_episodes
from tools.pipeline.closed_loop import ClosedLoop, constant_command

EPISODES_PER_CORE = 25  # enough that the workers' start-up (imports, kernel cache) is a small part
TICK_RUN_S = 10.0
BLOCK_TICKS = 250  # 0.5 s of robot time per block when the old and new tick alternate
WARMUP_ACTS = 20  # after the histories have filled
OLD_TICK = tick_profile.OLD_TICK  # the tick before the compiled kernels and daqp


class _TimedPolicy:
    """A policy wrapper that records the wall time of each act(), and the CPU time its thread spent in it."""

    def __init__(self, policy):
        self.policy, self.times_ms, self.cpu_ms = policy, [], []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        start, cpu = time.perf_counter(), time.thread_time()
        output = self.policy.act(observation)
        self.times_ms.append((time.perf_counter() - start) * 1e3)
        self.cpu_ms.append((time.thread_time() - cpu) * 1e3)
        return output


def bench_collection() -> dict:
    """Episodes per minute of the parallel collector."""
    workers = os.cpu_count() or 1
    result = steady_state_episodes.collect(EPISODES_PER_CORE * workers, seed=12345, quiet=True,
                                          distribution="clipped")  # as in earlier runs: no falls shorten episodes
    return {"collect_episodes_per_min": round(EPISODES_PER_CORE * workers / result["wall_s"] * 60.0, 1),
            "collect_workers": workers}


def interleaved_ticks(configs: dict[str, dict], run_s: float = TICK_RUN_S) -> dict[str, _TimedPolicy]:
    """Each named policy config timed (wall and CPU ms per tick), each on its own simulation, in alternating blocks."""
    runs = []
    for config in configs.values():
        sim = build_simulation(load_scenario(), seed=0)
        sim.reset()
        policy = _TimedPolicy(make_policy("mpc+finetune", config))
        runs.append((sim, ClosedLoop(sim, policy, constant_command([0.0, 1.0, 0.0])), policy))
    blocks = int(round(run_s / runs[0][0].control_dt)) // BLOCK_TICKS
    for block in range(blocks):
        for sim, loop, _ in runs:
            for tick in range(block * BLOCK_TICKS, (block + 1) * BLOCK_TICKS):
                command, delta = loop.command(sim.time_s, sim.state.estimate)
                loop.observe(tick, sim.step(command, delta), sim)
    return {name: policy for name, (_, _, policy) in zip(configs, runs)}


def bench_adapter_tick() -> dict:
    """Median and p99 of the framework policy's tick with finetuning on, old and new interleaved, and the split."""
    tick_profile.warm_up()
    timed = interleaved_ticks({"new": {}, "old": OLD_TICK})
    new, old = (np.array(timed[name].times_ms[WARMUP_ACTS:]) for name in ("new", "old"))
    new_cpu, old_cpu = (np.array(timed[name].cpu_ms[WARMUP_ACTS:]) for name in ("new", "old"))
    split = tick_profile.timed_split(make_policy("mpc+finetune"), TICK_RUN_S)
    results = {"adapter_tick_ms_p50": round(float(np.percentile(new, 50)), 3),
               "adapter_tick_ms_p99": round(float(np.percentile(new, 99)), 3),
               "adapter_tick_ms_p50_old": round(float(np.percentile(old, 50)), 3),
               "adapter_tick_speedup": round(float(np.median(old) / np.median(new)), 2),
               # the thread's CPU time in the tick: what a tick costs when the process is not preempted in it
               "adapter_tick_cpu_ms_p50": round(float(np.median(new_cpu)), 3),
               "adapter_tick_cpu_ms_p50_old": round(float(np.median(old_cpu)), 3),
               "adapter_tick_cpu_speedup": round(float(np.median(old_cpu) / np.median(new_cpu)), 2),
               "adapter_ticks_timed": int(new.size)}
    results.update({f"adapter_tick_split_{part}_ms": round(value, 3) for part, value in split.items()})
    return results


def bench_mpc_solvers() -> dict:
    """Per-solver set-up of G and solve on the recorded problems, the solvers taking turns on each problem."""
    forms = adapter_qp_problems.record_problems()
    times: dict[str, list[float]] = {solver: [] for solver in SOLVERS}
    for form in forms.values():
        solved = {solver: adapter_qp_problems.replay_steps(form, solver) for solver in SOLVERS}
        for _ in form.problems:
            for solver, steps in solved.items():
                times[solver].append(next(steps)[1])
    results = {f"adapter_mpc_solve_ms_p50_{solver}": round(float(np.median(values)) * 1e3, 4)
               for solver, values in times.items()}
    results["adapter_mpc_problems"] = len(times["osqp"])
    for solver in SOLVERS:
        if solver != "osqp":
            results[f"adapter_mpc_solver_speedup_{solver}_over_osqp"] = round(
                float(np.median(times["osqp"]) / np.median(times[solver])), 2)
    return results


def adapter() -> dict:
    """The adapter's figures alone (``python -m tools.bench.run --sections tools.bench.bench_adapter:adapter``)."""
    return {**bench_adapter_tick(), **bench_mpc_solvers()}


def run() -> dict:
    """Every section."""
    return {**adapter(), **bench_collection()}
