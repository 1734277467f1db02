"""Benchmarks of the offline pipeline and the adapter tick (sections of `make bench`).

`collect_episodes_per_min`: steady-state data collection on every core (10 s episodes, stand-up
included), from a collection of 25 episodes per core, workers' start-up included. `adapter_tick_ms_p50/p99`: one call of
the `mpc+finetune` policy (MLP, both filters, MPC) with the shipped models, timed inside an
in-process closed-loop run at 1 m/s, so the observations are real.
"""

from __future__ import annotations

import os
import time

import numpy as np
import torch

from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.pipeline import collect_steady_state
from tools.pipeline.closed_loop import constant_command, run_closed_loop

EPISODES_PER_CORE = 25  # enough that the workers' start-up (imports, kernel cache) is a small part
TICK_RUN_S = 10.0


class _TimedPolicy:
    """A policy wrapper that records the wall time of each act()."""

    def __init__(self, policy):
        self.policy, self.times_ms = policy, []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        start = time.perf_counter()
        output = self.policy.act(observation)
        self.times_ms.append((time.perf_counter() - start) * 1e3)
        return output


def bench_collection() -> dict:
    """Episodes per minute of the parallel collector."""
    workers = os.cpu_count() or 1
    result = collect_steady_state.collect(EPISODES_PER_CORE * workers, seed=12345, quiet=True,
                                          distribution="clipped")  # as in earlier runs: no falls shorten episodes
    return {"collect_episodes_per_min": round(EPISODES_PER_CORE * workers / result["wall_s"] * 60.0, 1),
            "collect_workers": workers}


def bench_adapter_tick() -> dict:
    """Median and p99 of the framework policy's tick with finetuning on."""
    torch.set_num_threads(1)
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    policy = _TimedPolicy(make_policy("mpc+finetune"))
    run_closed_loop(sim, policy, constant_command([0.0, 1.0, 0.0]), TICK_RUN_S)
    times = np.array(policy.times_ms[20:])  # after the histories have filled
    return {"adapter_tick_ms_p50": round(float(np.percentile(times, 50)), 3),
            "adapter_tick_ms_p99": round(float(np.percentile(times, 99)), 3),
            "adapter_ticks_timed": int(times.size)}


def run() -> dict:
    """Both sections."""
    return {**bench_adapter_tick(), **bench_collection()}
