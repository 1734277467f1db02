"""The soak's figure: RSS, P traces, W norms, UDP queues and tape latency against robot time."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen

MIB = 1024.0 * 1024.0
PROCESSES = ("robot", "adapter")
FILTERS = ("dmdc", "mlp")


def _minutes(samples: list[dict]) -> list[float]:
    """Robot time of each sample, min."""
    return [s["robot_time_s"] / 60.0 for s in samples]


def _column(samples: list[dict], key: str, scale: float = 1.0) -> list[float]:
    """One sample field, NaN where missing."""
    return [s[key] / scale if s.get(key) is not None else float("nan") for s in samples]


def _filter_column(samples: list[dict], key: str) -> list[float]:
    """Per-sample maximum of one filter figure, NaN before the first status."""
    return [s["filters_max"].get(key, float("nan")) for s in samples]


def _log_scale_where_positive(axis) -> None:
    """A log y axis when the axis holds a positive value; linear otherwise (matplotlib refuses log of none).

    A short soak can end before a filter's first update, leaving its norm 0 or NaN in every sample."""
    values = [value for line in axis.lines for value in line.get_ydata() if value == value]
    if any(value > 0.0 for value in values):
        axis.set_yscale("log")


def plot_soak(results: dict, path: str) -> None:
    """Write the five-panel soak figure to ``path``."""
    samples, run = results["samples"], results["run"]
    minutes = _minutes(samples)
    figure, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    for name in PROCESSES:
        axes[0].plot(minutes, _column(samples, f"rss_bytes_{name}", MIB), label=name)
        axes[3].plot(minutes, _column(samples, f"udp_rx_queue_bytes_{name}"), label=name)
    axes[0].axvline(run["warmup_s"] / 60.0, color="grey", linestyle=":", label="warm-up end")
    axes[0].set_ylabel("RSS, MiB")
    for name in FILTERS:
        axes[1].plot(minutes, _filter_column(samples, f"{name}_covariance_trace"), label=f"trace P {name}")
        axes[1].axhline(results["p_trace_cap"][name], linestyle="--", linewidth=0.8,
                        color=axes[1].lines[-1].get_color(), label=f"cap {name}")
        axes[2].plot(minutes, _filter_column(samples, f"{name}_weight_norm"), label=f"||W|| {name}")
    _log_scale_where_positive(axes[1])
    axes[1].set_ylabel("trace P (max per 10 s)")
    _log_scale_where_positive(axes[2])
    axes[2].set_ylabel("||W||_F (max per 10 s)")
    axes[3].set_ylabel("UDP rx queue, bytes")
    axes[4].plot(minutes, _column(samples, "tape_latency_ms_p50"), label="p50")
    axes[4].plot(minutes, _column(samples, "tape_latency_ms_p99"), label="p99")
    axes[4].set_ylabel("tape latency, ms")
    axes[4].set_xlabel("robot time, min")
    for axis in axes:
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper left", fontsize=8, ncol=4)
    verdict = "PASS" if results["pass"]["all"] else "FAIL"
    reached = results.get("robot_summary", {}).get("robot_time_s", 0.0) / 60.0
    fall = results.get("robot_summary", {}).get("fall_reason")
    figure.suptitle(f"Soak, {run['policy']}, lockstep: {reached:.1f} of {run['minutes_robot_time']:g} robot min in "
                    f"{run['wall_s'] / 60.0:.1f} wall min, falls {results['falls']}"
                    f"{' (' + fall + ')' if fall else ''}: {verdict}")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
