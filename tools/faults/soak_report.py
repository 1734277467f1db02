"""Soak samples -> figures, pass criteria, ``results/soak.json`` and ``results/soak.png``.

    python -m tools.faults.soak_report results/soak.json   # recompute figures and plot from the samples in it

Definitions (robot time throughout):

- ``falls``: 1 when the robot fell (a fall ends the run), else 0.
- ``rss_growth_pct_<process>``: 100 (last - baseline) / baseline, where baseline is the median RSS
  of the first ``RSS_SAMPLES`` samples at or after the warm-up (numba kernels compiled, histories
  and caches full) and last the median of the last ``RSS_SAMPLES`` samples. Pass: under 5 %.
- ``p_trace_max`` / ``w_norm_max``: maxima over every adapter status of the run (50 Hz), per filter.
  P bounded: every figure finite and at most the filter's trace cap; W bounded: finite. Either is
  also "still growing" when its maximum over the last third exceeds ``GROWTH_FACTOR`` times the
  maximum before it; a pass needs neither to be still growing.
- ``tape_latency_ms_p99_first_10min`` / ``_last_10min``: median of the 10 s windows' p99 round trip
  (robot's view: state published -> answering tape received) over the first / last 10 minutes of
  the robot time reached (halves of it when shorter than 20 minutes). Flat: last <= ``LATENCY_FACTOR`` first +
  ``LATENCY_SLACK_MS``.
- queue depths: bytes waiting in each process's LCM UDP sockets at each sample, max and last.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import statistics
import sys

from adapter.adapter_stats import parse_summary as parse_adapter_summary
from robot_sim.robot_loop_stats import parse_summary as parse_robot_summary

PROCESSES = ("robot", "adapter")
FILTERS = ("dmdc", "mlp")
RSS_SAMPLES = 3
RSS_GROWTH_LIMIT_PCT = 5.0
GROWTH_FACTOR = 1.5
LATENCY_WINDOW_S = 600.0
LATENCY_FACTOR = 1.5
LATENCY_SLACK_MS = 1.0


def rss_growth_pct(samples: list[dict], name: str, warmup_s: float) -> float | None:
    """RSS growth of process ``name`` from the warm-up baseline to the end, %."""
    values = [(s["robot_time_s"], s[f"rss_bytes_{name}"]) for s in samples if s[f"rss_bytes_{name}"]]
    after = [rss for t, rss in values if t >= warmup_s]
    if len(after) < 2 * RSS_SAMPLES:
        return None
    baseline, last = statistics.median(after[:RSS_SAMPLES]), statistics.median(after[-RSS_SAMPLES:])
    return 100.0 * (last - baseline) / baseline


def filter_caps() -> dict[str, float]:
    """Trace caps of the DMDc and MLP filters of the ``mpc+finetune`` policy with the shipped models."""
    from adapter.framework_build import build_mpc_finetune

    policy = build_mpc_finetune({})
    return {"dmdc": policy.dmdc_filter.max_covariance_trace, "mlp": policy.mlp.filter.max_covariance_trace}


def _series(samples: list[dict], field: str) -> list[float]:
    """Per-sample maxima of one filter figure (samples before the first status are skipped)."""
    return [s["filters_max"][field] for s in samples if field in s["filters_max"]]


def _still_growing(values: list[float]) -> bool:
    """Whether the maximum over the last third exceeds GROWTH_FACTOR times the maximum before it."""
    split = len(values) - len(values) // 3
    if split < 1 or split == len(values):
        return False
    return max(values[split:]) > GROWTH_FACTOR * max(values[:split])


def filter_figures(samples: list[dict], caps: dict[str, float]) -> dict:
    """Maxima of P traces and W norms, and their boundedness."""
    out = {"p_trace_max": {}, "w_norm_max": {}, "p_trace_cap": caps, "criteria": {}}
    for name in FILTERS:
        traces, norms = _series(samples, f"{name}_covariance_trace"), _series(samples, f"{name}_weight_norm")
        out["p_trace_max"][name] = max(traces) if traces else None
        out["w_norm_max"][name] = max(norms) if norms else None
        out["criteria"][f"p_{name}_finite_and_capped"] = bool(traces) and all(
            math.isfinite(v) and v <= caps[name] * (1 + 1e-9) for v in traces)
        out["criteria"][f"w_{name}_finite"] = bool(norms) and all(math.isfinite(v) for v in norms)
        out["criteria"][f"p_{name}_not_growing"] = not _still_growing(traces)
        out["criteria"][f"w_{name}_not_growing"] = not _still_growing(norms)
    return out


def latency_figures(samples: list[dict], duration_s: float) -> dict:
    """Median window p99 over the first and last 10 minutes (halves of a shorter run)."""
    window = min(LATENCY_WINDOW_S, duration_s / 2.0)
    windows = [(s["robot_time_s"], s["tape_latency_ms_p99"]) for s in samples if s["tape_latency_ms_p99"] is not None]
    first = [v for t, v in windows if t <= window]
    last = [v for t, v in windows if t > duration_s - window]
    p99_first = statistics.median(first) if first else None
    p99_last = statistics.median(last) if last else None
    flat = p99_first is not None and p99_last is not None and p99_last <= LATENCY_FACTOR * p99_first + LATENCY_SLACK_MS
    return {"tape_latency_ms_p99_first_10min": p99_first, "tape_latency_ms_p99_last_10min": p99_last,
            "tape_latency_window_s": window, "tape_latency_ms_p99_max": max((v for _, v in windows), default=None),
            "latency_flat": flat}


def queue_figures(samples: list[dict]) -> dict:
    """Max and last UDP receive queue (bytes) and last drop count of each process."""
    out = {}
    for name in PROCESSES:
        depths = [s[f"udp_rx_queue_bytes_{name}"] for s in samples if s[f"udp_rx_queue_bytes_{name}"] is not None]
        drops = [s[f"udp_drops_{name}"] for s in samples if s[f"udp_drops_{name}"] is not None]
        out[name] = {"rx_queue_bytes_max": max(depths, default=None),
                     "rx_queue_bytes_last": depths[-1] if depths else None,
                     "drops_last": drops[-1] if drops else None, "samples": len(depths)}
    return out


def summarise(samples: list[dict], robot: dict, adapter: dict, run_info: dict) -> dict:
    """All figures and the pass criteria of one soak (``robot``/``adapter``: the processes' JSON summaries)."""
    duration_s = run_info["minutes_robot_time"] * 60.0
    falls = 1 if robot.get("fell") else 0
    growth = {name: rss_growth_pct(samples, name, run_info["warmup_s"]) for name in PROCESSES}
    filters = filter_figures(samples, filter_caps())
    latency = latency_figures(samples, robot.get("robot_time_s", duration_s))  # the time reached
    completed = (run_info["failure"] is None and bool(robot) and not robot.get("stopped_early")
                 and abs(robot.get("robot_time_s", 0.0) - duration_s) < 1e-6)
    criteria = {"completed": completed, "no_fall": completed and falls == 0,
                **{f"rss_growth_{name}_under_5pct": growth[name] is not None and growth[name] < RSS_GROWTH_LIMIT_PCT
                   for name in PROCESSES},
                **filters.pop("criteria"), "latency_flat": latency.pop("latency_flat")}
    criteria["all"] = all(criteria.values())
    return {"falls": falls, "robot_minutes_run": robot.get("robot_time_s", 0.0) / 60.0,
            "fall_reason": robot.get("fall_reason"), "rss_growth_pct_robot": growth["robot"], "rss_growth_pct_adapter": growth["adapter"],
            **filters, **latency, "queues": queue_figures(samples), "pass": criteria, "run": run_info,
            "robot_summary": robot, "adapter_summary": adapter, "samples": samples}


def write_results(samples: list[dict], outputs: dict[str, str], run_info: dict, *, out: str,
                  plot: str | None) -> dict:
    """Summarise, write the JSON (and the plot), print the headline figures; returns the results."""
    robot = parse_robot_summary(outputs.get("robot", "")) or {}
    adapter = parse_adapter_summary(outputs.get("adapter", "")) or {}
    results = summarise(samples, robot, adapter, run_info)
    _write(results, out, plot)
    return results


def _write(results: dict, out: str, plot: str | None) -> None:
    """The JSON (with the provenance recorded when the soak started, else none), the plot and the headline."""
    results["provenance"] = results.get("run", {}).pop("provenance", None)
    path = pathlib.Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1, sort_keys=False) + "\n")
    if plot:
        from tools.faults.soak_plot import plot_soak

        plot_soak(results, plot)
    print(headline(results), flush=True)




def headline(results: dict) -> str:
    """The figures a reader checks first, one per line."""
    keys = ("falls", "rss_growth_pct_robot", "rss_growth_pct_adapter", "p_trace_max", "w_norm_max",
            "tape_latency_ms_p99_first_10min", "tape_latency_ms_p99_last_10min")
    run = results["run"]
    lines = [f"soak: {run['minutes_robot_time']:g} robot min asked, {robot_minutes_run(results):.2f} run, "
             f"in {run['wall_s']:.0f} s wall"]
    lines += [f"  {key}: {_rounded(results[key])}" for key in keys]
    lines.append(f"  queues: {_rounded(results['queues'])}")
    lines.append(f"  pass: {results['pass']['all']}  {_rounded(results['pass'])}")
    return "\n".join(lines)


def robot_minutes_run(results: dict) -> float:
    """Robot time the run reached, min (less than asked after a fall or a failure)."""
    return results.get("robot_summary", {}).get("robot_time_s", 0.0) / 60.0


def _rounded(value):
    """``value`` with floats to 4 significant figures, for printing."""
    if isinstance(value, float):
        return float(f"{value:.4g}")
    if isinstance(value, dict):
        return {key: _rounded(item) for key, item in value.items()}
    return value


def main(argv: list[str] | None = None) -> int:
    """Recompute the figures of a soak JSON from its samples and summaries, rewrite it and its plot."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("json")
    parser.add_argument("--plot", default=None, help="default: the JSON's name with .png")
    args = parser.parse_args(argv)
    old = json.loads(pathlib.Path(args.json).read_text())
    results = summarise(old["samples"], old["robot_summary"], old["adapter_summary"],
                        {**old["run"], "provenance": old.get("provenance")})  # the run's, not this recompute's
    _write(results, args.json, args.plot or str(pathlib.Path(args.json).with_suffix(".png")))
    return 0 if results["pass"]["all"] else 1


if __name__ == "__main__":
    sys.exit(main())
