"""The benchmark table of docs/performance.md, written from the kept bench runs (`python -m tools.bench.bench_table`).

`make bench` writes `bench/results.json` (the latest run) and keeps a copy of every run in
`bench/runs/`. This tool renders the table between the `<!-- bench-table -->` markers of
docs/performance.md (``--doc`` another file):
each figure of the latest run, its goal, and its range over the newest kept runs (the repeats of
the present code) and over all of them, so the spread of this noisy shared machine is in the
table, not in prose.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

BENCH_DIR = pathlib.Path("bench")
TABLE_DOC = "docs/performance.md"  # the page that holds the table between the markers
START, END = "<!-- bench-table -->", "<!-- /bench-table -->"
RECENT_RUNS = 3  # the newest runs, usually the repeated runs of the code on main
# (key, what it measures, goal as text; empty when the figure has no goal)
ROWS = (
    ("sim_realtime_factor", "one robot in one process, full estimator and convex MPC", ">= 15"),
    ("sim_compiled_realtime_factor_interleaved", "the same, timed interleaved with the old path", ">= 15"),
    ("sim_tick_us_mean", "mean 2 ms control tick, us", ""),
    ("sim_speedup_vs_reference", "new path over the numpy/sparse-OSQP path, interleaved in one run", ""),
    ("sim_reference_realtime_factor", "the old path, same run", ""),
    ("sim_speedup_compiled_over_numpy_tick", "compiled tick over the numpy tick, both with the condensed MPC", ""),
    ("sim_numpy_tick_condensed_mpc_realtime_factor", "the numpy tick with the condensed MPC, same run", ""),
    ("cmpc_solve_ms_p50", "convex MPC solve with its Python-side update, in the sim", "<= 0.5"),
    ("cmpc_solve_ms_p99", "", ""),
    ("cmpc_speedup_daqp_vs_condensed_daqp_numpy_build_p50",
     "solve with the compiled QP build over the numpy build, recorded problems, round robin", ""),
    ("cmpc_force_error_max_n", "chosen solver against a tight solve, over the recorded problems", "<= 1.0"),
    ("cmpc_recorded_problems", "trot, turn, lateral and mixed problems", ">= 500"),
    ("realtime_overruns_per_s", "robot in real-time mode with an adapter, two processes", "<= 3"),
    ("realtime_overruns_per_s_floor", "the same pacer around an empty tick, same run", ""),
    ("realtime_late_events_per_s", "runs of consecutive overruns (a stall and its catch-up count once)", ""),
    ("realtime_late_events_per_s_floor", "the same for the empty tick", ""),
    ("realtime_runtime_overruns", "ticks whose own compute exceeded 2 ms, in the 60 s", ""),
    ("realtime_worst_tick_runtime_ms", "longest tick compute in the 60 s, ms", ""),
    ("realtime_run_s", "length of each of those two runs, s", "60"),
    ("lcm_roundtrip_ms_p50", "state published to answering tape received, real time", "<= 0.5"),
    ("lcm_roundtrip_ms_p99", "", ""),
    ("lcm_pingpong_ms_p50", "bare LCM echo between two processes (the floor)", ""),
    ("realtime_adapter_tick_ms_p50", "the passthrough adapter's tick in those real-time runs", ""),
    ("realtime_scheduling", "scheduling of the real-time figures above", ""),
    ("realtime_overruns_per_s_without_rt", "real-time overruns under the ordinary scheduler, interleaved", ""),
    ("realtime_overruns_per_s_floor_without_rt", "the empty-tick floor under the ordinary scheduler", ""),
    ("lcm_roundtrip_ms_p50_without_rt", "round trip under the ordinary scheduler, interleaved", ""),
    ("lockstep_realtime_factor", "two processes, lockstep, full controller", ">= 6"),
    ("lockstep_realtime_factor_without_rt", "the same under the ordinary scheduler, interleaved", ""),
    ("collect_episodes_per_min", "steady-state collection, 2 workers, start-up included", ">= 200"),
    ("state_encode_speedup", "robot_state_t encode: generated class over one struct, interleaved", ""),
    ("state_encode_us_p50_struct", "the struct encode, us", ""),
    ("state_decode_speedup", "robot_state_t decode and check: generated class over one struct, interleaved", ""),
    ("state_decode_us_p50_struct", "the struct decode, us", ""),
    ("adapter_tick_ms_p50", "`mpc+finetune` policy tick (compiled kernels, warm_daqp), in-process run at 1 m/s", "<= 0.5"),
    ("adapter_tick_ms_p99", "", ""),
    ("adapter_tick_ms_p50_old", "the old tick (numpy, OSQP), interleaved in the same run", ""),
    ("adapter_tick_speedup", "old tick median over new", ""),
    ("adapter_tick_cpu_ms_p50", "the same tick by its thread's CPU time (not preempted time), same run", ""),
    ("adapter_tick_cpu_ms_p50_old", "the old tick by its CPU time, same run", ""),
    ("adapter_tick_cpu_speedup", "old tick median over new, by CPU time", ""),
    ("adapter_tick_split_mlp_step_ms",
     "per-part split of the tick, median ms: the MLP step (checks, estimate, du_ss, reference; one call)", ""),
    ("adapter_tick_split_learning_ms", "... learning (embedding, both RLS updates, the MPC's G and F)", ""),
    ("adapter_tick_split_mpc_ms", "... the MPC's solve (q, l, u, G's factor, warm start or daqp)", ""),
    ("adapter_tick_split_harm_guard_ms", "... the harm guard", ""),
    ("adapter_tick_split_other_ms", "... the rest of the tick", ""),
    ("adapter_mpc_solve_ms_p50_warm_daqp", "new G and solve of a recorded adapter QP: warm active set, else daqp", ""),
    ("adapter_mpc_solve_ms_p50_daqp", "the same on daqp alone, the solvers taking turns problem by problem", ""),
    ("adapter_mpc_solve_ms_p50_osqp", "the same on OSQP (the oracle)", ""),
    ("adapter_mpc_solver_speedup_warm_daqp_over_osqp", "", ""),
    ("lockstep_realtime_factor_mpc", "two processes, lockstep, the default `mpc+finetune` adapter", ">= 8"),
    ("lockstep_speedup_mpc_over_old_tick", "over the same with the old tick, alternating runs", ""),
    ("lcm_roundtrip_ms_p50_mpc", "round trip in real time with the `mpc+finetune` adapter", "<= 1"),
    ("adapter_first_tape_s", "adapter process start to its first tape played by a walking robot", "<= 1.5"),
    ("adapter_first_tape_s_old", "the same for the adapter before this work, alternating starts", ""),
)


def load_runs(bench_dir: pathlib.Path = BENCH_DIR) -> tuple[dict, list[dict]]:
    """The latest results and every kept run (oldest first)."""
    latest = json.loads((bench_dir / "results.json").read_text())
    runs = [json.loads(path.read_text()) for path in sorted((bench_dir / "runs").glob("*.json"))]
    return latest, runs


def _number(value) -> str:
    """A figure as text."""
    return "n/a" if value is None else f"{value:g}" if isinstance(value, float) else str(value)


def _spread(runs: list[dict], key: str) -> str:
    """min – max of a figure over runs, or n/a when none has it."""
    values = [run[key] for run in runs if isinstance(run.get(key), (int, float))]
    return f"{_number(min(values))} – {_number(max(values))}" if values else "n/a"


def render(latest: dict, runs: list[dict], recent: int = RECENT_RUNS) -> str:
    """The markdown table: latest value, range over the ``recent`` newest runs, range over all."""
    lines = [f"| figure | what | latest | range over the {recent} newest runs | range over all {len(runs)} runs "
             "| goal |",
             "|---|---|---|---|---|---|"]
    for key, what, goal in ROWS:
        lines.append(f"| `{key}` | {what} | {_number(latest.get(key))} | {_spread(runs[-recent:], key)} | "
                     f"{_spread(runs, key)} | {goal} |")
    return "\n".join(lines)


def run(doc: str = TABLE_DOC, bench_dir: str = str(BENCH_DIR)) -> str:
    """Rewrite the table in ``doc`` between the markers; return the table."""
    latest, runs = load_runs(pathlib.Path(bench_dir))
    table = render(latest, runs)
    path = pathlib.Path(doc)
    text = path.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{doc}: no {START} ... {END} markers to write the table between")
    head, rest = text.split(START, 1)
    path.write_text(f"{head}{START}\n{table}\n{END}{rest.split(END, 1)[1]}")
    return table


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doc", "--readme", dest="doc", default=TABLE_DOC,
                        help=f"markdown file with the table markers (default {TABLE_DOC})")
    parser.add_argument("--bench-dir", default=str(BENCH_DIR))
    args = parser.parse_args(argv)
    print(run(args.doc, args.bench_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
