"""Figure 6, impulse rejection: three operating points, both DMDc-MPC forms, in process and over LCM.

    python -m tools.paper.figure6 [--seeds 0 1 2] [--policy mpc] [--no-wire] [--mode realtime]

Cases per operating point and seed: ``without`` (the base controller alone, ``passthrough``), ``free``
(the DMDc-MPC whose first step may move) and ``paper`` (the paper's form, du_0 fixed to the offset
playing now). Each case runs in process (``tools.pipeline.closed_loop``, workers in parallel) and through the two
LCM processes (``tools.paper.impulse_wire``, one at a time, real time by default, the robot's overrun count
kept with each run). Each seed delays the four kicks by its own part of a gait cycle
(``tools.pipeline.impulse_protocol.kick_times``), so the seeds sample where in the stride a push lands, and not
only the sensor noise; both paths of a seed get the same kicks. The score is the mean |true -
commanded| velocity along the kick over the 2 s
after each kick (``tools.pipeline.impulse_protocol.kick_response``), averaged over the four kicks; claims are computed
on its mean over seeds. Writes ``results/impulse.json`` and ``results/impulse.png``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import pathlib
import sys
import tempfile

import numpy as np
import yaml
from tqdm import tqdm

from tools.pipeline import parallel, provenance
from tools.paper import figure6_claims
from tools.paper.figure6_plot import plot
from tools.paper.claims import claim, over_seeds, write_result
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import RESULTS, ExperimentRun, run_experiment_batch
from tools.pipeline.impulse_protocol import OPERATING_POINTS, PAPER_FORMS, impulse_schedule, kick_response, kick_times

SEEDS = (0, 1, 2)
DURATION_S = 24.0
CASES = ("without", "free", "paper")
PATHS = ("in_process", "wire")
FIGURE_PATH = RESULTS / "impulse.png"
LATENCY_POINT = "forward_trot"  # where both forms also run with late tapes
LATENCY_DELAY_MS = 20.0  # one adapter period: the new tape's step 0 is over before it arrives
WIRE_CACHE = pathlib.Path("out") / "impulse_wire_cases.jsonl"  # finished LCM runs, so a long run can resume


def _policy(case: str, policy: str) -> tuple[str, dict | None]:
    """Policy name and config of a case."""
    return ("passthrough", None) if case == "without" else (policy, PAPER_FORMS[case])


def case_list(seeds) -> list[tuple[str, str, int]]:
    """Every (operating point, case, seed)."""
    return [(point, case, seed) for point in OPERATING_POINTS for case in CASES for seed in seeds]


def run_in_process(cases, policy: str, workers=None, ray_address=None) -> dict:
    """Scores and 50 Hz error curves of every case, in worker processes, with a progress bar."""
    runs = []
    for point, case, seed in cases:
        command, axis = OPERATING_POINTS[point]
        name, config = _policy(case, policy)
        runs.append(ExperimentRun(name, constant_command(command), DURATION_S, seed, policy_config=config,
                                  scenario_overrides={"disturbances": {"impulses": impulse_schedule(axis, seed)}}))
    with tqdm(total=len(runs), desc="figure 6 in process", unit="run", file=sys.stderr) as bar:
        outputs = parallel.run_jobs(run_experiment_batch, runs, workers, ray_address,
                                    on_result=lambda _index, _result: bar.update())
    scores, curves = {}, {}
    for (point, case, seed), (arrays, fell) in zip(cases, outputs):
        axis = OPERATING_POINTS[point][1]
        scores[(point, case, seed)] = {"fell": fell, **kick_response(arrays, axis, kick_times(seed))}
        curves[(point, case, seed)] = (arrays["time_s"], np.abs(arrays[f"true_{axis}"] - arrays[f"u_{axis}"]))
    return {"scores": scores, "curves": curves}


def run_over_wire(cases, policy: str, mode: str, cache: pathlib.Path | None = WIRE_CACHE,
                  delay_ms: float = 0.0, realtime_scheduling: bool = False) -> dict:
    """Scores and robot counters of every case through ``tools.operate.launch``, one after another.

    Each finished case is appended to ``cache`` (JSON lines) and a case found there is not run again,
    so an interrupted run resumes; delete the file to measure afresh. ``delay_ms`` > 0 puts the link
    emulator between the processes, delaying every message from adapter to robot by that much;
    ``realtime_scheduling`` runs robot and adapter under SCHED_FIFO on a CPU each.
    """
    from tools.paper.impulse_wire import at_adapter_ticks, run_case
    done = _read_cache(cache, policy, mode, delay_ms, realtime_scheduling)
    reused = sum(key in done for key in cases)
    if reused:
        print(f"[figure6] reusing {reused} finished LCM runs from {cache} (delete it to measure afresh)",
              file=sys.stderr, flush=True)
    scores = {}
    label = f"figure 6 over LCM ({mode}{f', tapes {delay_ms:g} ms late' if delay_ms else ''})"
    for point, case, seed in tqdm(cases, desc=label, unit="run", file=sys.stderr):
        if (point, case, seed) in done:
            scores[(point, case, seed)] = done[(point, case, seed)]
            continue
        command, axis = OPERATING_POINTS[point]
        name, config = _policy(case, policy)
        with _delay_file(delay_ms) as link_faults:
            arrays, counters = run_case(command=command, impulses=impulse_schedule(axis, seed), policy=name,
                                        policy_config=config, seed=seed, duration_s=DURATION_S, mode=mode,
                                        link_faults=link_faults, realtime_scheduling=realtime_scheduling)
        arrays = at_adapter_ticks(arrays)
        response = kick_response(arrays, axis, kick_times(seed)) if arrays["time_s"].size else {"mean_avg": None}
        scores[(point, case, seed)] = {**counters, **response}
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            with cache.open("a") as handle:
                handle.write(json.dumps({"key": [point, case, seed], "policy": policy, "mode": mode,
                                         "duration_s": DURATION_S, "delay_ms": delay_ms,
                                         "kicks_s": list(kick_times(seed)),
                                         "realtime_scheduling": realtime_scheduling,
                                         "score": scores[(point, case, seed)]}) + "\n")
    return {"scores": scores, "reused": reused}


@contextlib.contextmanager
def _delay_file(delay_ms: float):
    """A link fault file delaying every adapter-to-robot message by ``delay_ms`` (None for no emulator)."""
    if not delay_ms:
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="figure6_delay_") as directory:
        path = pathlib.Path(directory) / "delay.yaml"
        path.write_text(yaml.safe_dump({"description": f"tapes {delay_ms:g} ms late", "seed": 0,
                                        "adapter_to_robot": {"default": {"delay_ms": float(delay_ms)}}}))
        yield str(path)


def _read_cache(cache: pathlib.Path | None, policy: str, mode: str, delay_ms: float = 0.0,
                realtime_scheduling: bool = False) -> dict:
    """Finished wire cases of the same policy, mode, duration, delay, scheduling and kick times, by (point, case,
    seed)."""
    if cache is None or not cache.exists():
        return {}
    done = {}
    for line in cache.read_text().splitlines():
        record = json.loads(line)
        key = (record["policy"], record["mode"], record["duration_s"], record.get("delay_ms", 0.0),
               record.get("realtime_scheduling", False))
        point, case, seed = record["key"]
        same_kicks = record.get("kicks_s") == list(kick_times(int(seed)))
        if key == (policy, mode, DURATION_S, delay_ms, realtime_scheduling) and same_kicks:
            done[(point, case, int(seed))] = record["score"]
    return done


def summarise(scores: dict, seeds) -> dict:
    """Per operating point and case: each seed's score and the summary over seeds (None if any run failed)."""
    return {point: {case: case_summary(scores, point, case, seeds) for case in CASES} for point in OPERATING_POINTS}


def case_summary(scores: dict, point: str, case: str, seeds) -> dict:
    """One case's score per seed, and its post-kick error over seeds (None when a run fell or failed)."""
    per_seed = {str(seed): scores[(point, case, seed)] for seed in seeds}
    values = [row["mean_avg"] for row in per_seed.values()]
    usable = all(v is not None for v in values) and not any(row["fell"] for row in per_seed.values())
    return {"seeds": per_seed, "post_kick_error": over_seeds(values) if usable else None}


def _mean(table: dict, point: str, case: str) -> float:
    """Mean over seeds of a case's post-kick error (NaN when the case has no usable summary)."""
    summary = table[point][case]["post_kick_error"]
    return float("nan") if summary is None else summary["mean"]


def adaptation_claim(table: dict, path: str, form: str) -> dict:
    """Post-kick error lower with adaptation at every operating point (means over seeds)."""
    reductions = {point: 1.0 - _mean(table, point, form) / _mean(table, point, "without") for point in OPERATING_POINTS}
    values = np.array(list(reductions.values()))
    smallest = float(values.min()) if np.all(np.isfinite(values)) else float("nan")
    detail = ", ".join(f"{point} {100 * value:.1f} %" for point, value in reductions.items())
    return claim(f"figure 6 ({path}, {form} form): post-kick error lower with adaptation at all three points",
                 "smaller, faster-decaying error after each kick at the lateral trot, forward trot and turn",
                 smallest if np.isfinite(smallest) else "a case fell or did not run", bool(smallest > 0.0),
                 f"smallest reduction of the mean post-kick error over seeds; per point: {detail}")


def form_claim(table: dict, path: str) -> dict:
    """The paper's form against the free form: mean over points of the ratio of post-kick errors."""
    ratios = [_mean(table, point, "paper") / _mean(table, point, "free") for point in OPERATING_POINTS]
    mean_ratio = float(np.mean(ratios))  # NaN when a case fell or did not run
    return claim(f"figure 6 ({path}): the paper's form (du_0 fixed) is no worse than the free form",
                 "the paper's DMDc-MPC fixes du_0 = du_t to account for latency",
                 mean_ratio if np.isfinite(mean_ratio) else "a case fell or did not run", bool(mean_ratio <= 1.0),
                 "paper / free post-kick error, mean over the three points: "
                 + ", ".join(f"{p} {r:.3f}" for p, r in zip(OPERATING_POINTS, ratios)))


def claims_from_tables(tables: dict, latency: dict | None) -> list[dict]:
    """Every Figure 6 claim from the per-seed tables (and the latency study's claim): also from a committed JSON."""
    claims = [adaptation_claim(tables[path], path, form) for path in tables for form in PAPER_FORMS]
    claims += [form_claim(tables[path], path) for path in tables]
    claims += figure6_claims.claims(tables, figure6_claims.standard_error_agreement(tables) if "wire" in tables
                                    else None)
    return claims + ([latency["claim"]] if latency else [])


def recompute_claims(result: dict) -> list[dict]:
    """The claims of a results/impulse.json, recomputed from the per-seed scores it holds."""
    tables = {path: result[path] for path in PATHS if result.get(path)}
    return claims_from_tables(tables, result.get("latency_study"))


def latency_study(seeds, policy: str = "mpc", mode: str = "realtime", delay_ms: float = LATENCY_DELAY_MS,
                  realtime_scheduling: bool = False) -> dict:
    """Both forms at one operating point over the wire with tapes ``delay_ms`` late; the table and its claim."""
    cases = [(LATENCY_POINT, case, seed) for case in PAPER_FORMS for seed in seeds]
    scores = run_over_wire(cases, policy, mode, delay_ms=delay_ms, realtime_scheduling=realtime_scheduling)["scores"]
    table = {case: case_summary(scores, LATENCY_POINT, case, seeds) for case in PAPER_FORMS}
    means = [table[case]["post_kick_error"] for case in ("paper", "free")]
    ratio = means[0]["mean"] / means[1]["mean"] if all(means) else float("nan")
    record = claim(f"figure 6 (wire, tapes {delay_ms:g} ms late, {LATENCY_POINT}): the paper's form is no worse "
                   "than the free form", "the paper's DMDc-MPC fixes du_0 = du_t to account for latency",
                   ratio if np.isfinite(ratio) else "a case fell or did not run", bool(ratio <= 1.0),
                   "paper / free post-kick error, mean over seeds; means: "
                   + "; ".join(f"{case} {m['mean']:.4f}" for case, m in zip(("paper", "free"), means) if m))
    return {"point": LATENCY_POINT, "delay_ms": delay_ms, "mode": mode, **table, "claim": record}


def wire_scheduling(mode: str, wanted: bool = True) -> bool:
    """Whether the real-time LCM runs use SCHED_FIFO: wanted, real time, and granted by the OS (else a note)."""
    if not wanted or mode != "realtime":
        return False
    from common.realtime import ROBOT_RT_PRIORITY, RealtimeRefused, request_from_arguments
    try:
        request_from_arguments(ROBOT_RT_PRIORITY, None)
    except RealtimeRefused as refusal:
        print(f"[figure6] LCM runs under the ordinary scheduler: {refusal}", file=sys.stderr, flush=True)
        return False
    return True


def run(seeds=SEEDS, policy: str = "mpc", wire: bool = True, mode: str = "realtime", workers=None,
        ray_address=None, realtime_scheduling: bool = True) -> dict:
    """Figure 6 over ``seeds``: results with claims; writes the plot.

    Over LCM in real time, robot and adapter run under SCHED_FIFO on a CPU each where the OS grants it
    (``realtime_scheduling``), as a robot's controller runs; the JSON says which scheduling was used.
    """
    seeds = list(seeds)
    block = provenance.record(seeds=seeds)
    scheduling = wire and wire_scheduling(mode, realtime_scheduling)
    cases = case_list(seeds)
    local = run_in_process(cases, policy, workers, ray_address)
    tables = {"in_process": summarise(local["scores"], seeds)}
    reused = 0
    if wire:
        wire_runs = run_over_wire(cases, policy, mode, realtime_scheduling=scheduling)
        tables["wire"], reused = summarise(wire_runs["scores"], seeds), wire_runs["reused"]
    latency = latency_study(seeds, policy, mode, realtime_scheduling=scheduling) if wire else None
    claims = claims_from_tables(tables, latency)
    plot(local["curves"], tables, seeds[0], FIGURE_PATH)
    return {"figure": "Figure 6", "seeds": seeds, "policy": policy, "wire_mode": mode if wire else None,
            "wire_realtime_scheduling": scheduling,
            "duration_s": DURATION_S, "operating_points": {p: {"command": c, "axis": a}
                                                           for p, (c, a) in OPERATING_POINTS.items()},
            "score": "mean |true - commanded| along the kick over the 2 s after each kick, m/s, mean of 4 kicks",
            "kick_times_s": {str(seed): list(kick_times(seed)) for seed in seeds},
            "wire_runs_reused_from_cache": reused, **tables, "latency_study": latency, "claims": claims,
            "panels": [FIGURE_PATH.name], "provenance": block}


def main(argv: list[str] | None = None) -> int:
    """Run Figure 6 and write results/impulse.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--policy", default="mpc")
    parser.add_argument("--no-wire", action="store_true", help="in process only (no LCM runs)")
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--ordinary-scheduling", action="store_true",
                        help="LCM runs without SCHED_FIFO (by default robot and adapter take it where the OS "
                             "grants it)")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.policy, not args.no_wire, args.mode, args.workers, args.ray,
                 not args.ordinary_scheduling)
    write_result(result, RESULTS / "impulse.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
