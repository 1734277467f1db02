"""Benchmark of the convex MPC solvers on the same recorded problems, timed interleaved (`make bench`).

Problems come from in-process trot, turn, lateral and mixed runs (`robot_sim.cmpc_record`). Each
problem is handed to every solver in turn (round-robin), so machine noise hits all alike; each
solver keeps its own state across problems, as in use. Times include the Python-side update (model,
condensing, bounds). Force errors are the max abs component against a tight sparse solve.
`sparse_osqp` is `ConvexMpc` (the current locomotion MPC); the others are `CondensedConvexMpc`,
`condensed_osqp` at the operational tolerance and `condensed_osqp_eps1e8` at 1e-8 (the accuracy of
the active-set solvers, which solve to machine precision). `condensed_<solver>_numpy_build` is the
configured solver with the QP built by numpy (`compiled=False`, the oracle of the compiled build).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import time

import numpy as np

from robot_sim.cmpc import ConvexMpc, ConvexMpcConfig
from robot_sim.cmpc_condensed import CondensedConvexMpc
from robot_sim.cmpc_record import record_all, recording_control_dt_s, tight_reference_forces
from robot_sim.cmpc_solvers import SOLVERS

REFERENCE_SOLVER = "sparse_osqp"
MATCHED_OSQP = "condensed_osqp_eps1e8"  # OSQP on the condensed QP at the accuracy of the active-set solvers
MATCHED_OSQP_EPS = 1e-8
MS_PER_S = 1e3
DIGITS = 4


def _solvers(config: ConvexMpcConfig, control_dt_s: float) -> dict:
    """The sparse reference and one condensed MPC per installed dense solver, by name."""
    solvers = {REFERENCE_SOLVER: ConvexMpc(config, control_dt_s)}
    for name in sorted(SOLVERS):
        if importlib.util.find_spec(name) is not None:
            solvers[f"condensed_{name}"] = CondensedConvexMpc(dataclasses.replace(config, solver=name), control_dt_s)
    matched = dataclasses.replace(config, solver="osqp", solver_eps=MATCHED_OSQP_EPS)
    solvers[MATCHED_OSQP] = CondensedConvexMpc(matched, control_dt_s)
    solvers[_numpy_build(config)] = CondensedConvexMpc(config, control_dt_s, compiled=False)
    return solvers


def _numpy_build(config: ConvexMpcConfig) -> str:
    """Name of the configured solver with the numpy QP build."""
    return f"condensed_{config.solver}_numpy_build"


def _time_round_robin(solvers: dict, problems: list) -> tuple[dict, dict]:
    """Per solver: solve times (ms) and forces (n, 4, 3), every problem given to each solver in turn."""
    times = {name: [] for name in solvers}
    forces = {name: [] for name in solvers}
    for problem in problems:
        for name, solver in solvers.items():
            start = time.perf_counter()
            result = solver.solve(problem)
            times[name].append((time.perf_counter() - start) * MS_PER_S)
            forces[name].append(result)
    return times, {name: np.array(values) for name, values in forces.items()}


def _summary(name: str, times_ms: list, forces: np.ndarray, tight: np.ndarray, failures: int) -> dict:
    """Flat figures of one solver."""
    prefix = f"cmpc_compare_{name}"
    return {
        f"{prefix}_ms_p50": round(float(np.percentile(times_ms, 50)), DIGITS),
        f"{prefix}_ms_p99": round(float(np.percentile(times_ms, 99)), DIGITS),
        f"{prefix}_force_error_max_n": round(float(np.abs(forces - tight).max()), DIGITS),
        f"{prefix}_failures": failures,
    }


def run(per_command: int | None = None) -> dict:
    """Record problems, solve them with every solver interleaved, and return the flat figures."""
    by_command = record_all() if per_command is None else record_all(per_command)
    problems = [problem for run_problems in by_command.values() for problem in run_problems]
    control_dt_s, config = recording_control_dt_s(), ConvexMpcConfig()
    tight = tight_reference_forces(problems, control_dt_s, config)
    solvers = _solvers(config, control_dt_s)
    times, forces = _time_round_robin(solvers, problems)
    results = {"cmpc_recorded_problems": len(problems), "cmpc_condensed_solver": config.solver}
    for name, solver in solvers.items():
        results.update(_summary(name, times[name], forces[name], tight, solver.failures))
    chosen = f"condensed_{config.solver}"
    results["cmpc_force_error_max_n"] = results[f"cmpc_compare_{chosen}_force_error_max_n"]
    chosen_p50 = np.percentile(times[chosen], 50)
    for baseline in (REFERENCE_SOLVER, "condensed_osqp", MATCHED_OSQP, _numpy_build(config)):
        results[f"cmpc_speedup_{config.solver}_vs_{baseline}_p50"] = round(
            float(np.percentile(times[baseline], 50) / chosen_p50), 2)
    return results


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:48s} {value}")
