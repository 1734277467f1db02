"""Where in command space episodes fall: fall rate binned by yaw rate, v_x, |v_y| and planar speed.

Computed from a steady-state dataset's record of every attempted command and its falls, so a
collection from the paper's unclipped Gaussian says which commands the base controller cannot hold.
"""

from __future__ import annotations

import numpy as np

from tools.pipeline.datasets import load_dataset

# Bin edges per quantity of the command [wz rad/s, vx m/s, vy m/s]; the last bin is open-ended.
BINS = {
    "abs_wz_rps": (0.0, 0.5, 1.0, 1.5, 2.0, np.inf),
    "vx_mps": (-np.inf, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, np.inf),
    "abs_vy_mps": (0.0, 0.3, 0.6, 0.9, 1.2, np.inf),
    "planar_speed_mps": (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, np.inf),
}
CLIP_BOX = np.array([1.0, 1.5, 0.6])  # the clipped distribution's |wz|, |vx|, |vy| limits


def _quantities(commands: np.ndarray) -> dict[str, np.ndarray]:
    """The binned quantity of each command, per bin name."""
    return {"abs_wz_rps": np.abs(commands[:, 0]), "vx_mps": commands[:, 1], "abs_vy_mps": np.abs(commands[:, 2]),
            "planar_speed_mps": np.hypot(commands[:, 1], commands[:, 2])}


def _rate(fell: np.ndarray) -> float | None:
    """Share of True, or None for an empty set."""
    return float(fell.mean()) if fell.size else None


def fall_regions(commands: np.ndarray, fell: np.ndarray) -> dict:
    """Fall rate overall, inside and outside the clip box, and per bin of each quantity."""
    commands, fell = np.asarray(commands, float).reshape(-1, 3), np.asarray(fell, bool)
    if commands.shape[0] != fell.shape[0]:
        raise ValueError(f"{commands.shape[0]} commands but {fell.shape[0]} fall flags")
    inside = np.all(np.abs(commands) <= CLIP_BOX, axis=1)
    result = {"attempted": int(fell.size), "falls": int(fell.sum()), "fall_rate": _rate(fell),
              "inside_clip_box": {"attempted": int(inside.sum()), "fall_rate": _rate(fell[inside])},
              "outside_clip_box": {"attempted": int((~inside).sum()), "fall_rate": _rate(fell[~inside])},
              "bins": {}}
    for name, values in _quantities(commands).items():
        edges = BINS[name]
        result["bins"][name] = [
            {"low": edges[i], "high": edges[i + 1], "attempted": int(mask.sum()), "falls": int(fell[mask].sum()),
             "fall_rate": _rate(fell[mask])}
            for i in range(len(edges) - 1) for mask in [(values >= edges[i]) & (values < edges[i + 1])]]
    return result


def from_dataset(path: str) -> dict:
    """Fall regions of a collected dataset (its attempted commands and fall record)."""
    data = load_dataset(path)
    commands = data.arrays["attempted_command"]
    fell = np.zeros(commands.shape[0], bool)
    fell[np.asarray(data.meta["fall_episodes"], dtype=int)] = True
    return {"dataset": str(path), "distribution": data.meta.get("distribution", "clipped"),
            **fall_regions(commands, fell)}


def _label(low: float, high: float) -> str:
    """A bin's tick label."""
    if np.isinf(high):
        return f">{low:g}"
    return f"<{high:g}" if np.isinf(low) else f"{low:g}-{high:g}"


def plot(regions: dict, path: str, title: str = "") -> None:
    """Bar charts of the fall rate per bin, one panel per quantity, attempted counts on the bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(BINS), figsize=(14, 3.4))
    for axis, (name, bins) in zip(axes, regions["bins"].items()):
        rates = [b["fall_rate"] if b["fall_rate"] is not None else 0.0 for b in bins]
        bars = axis.bar(range(len(bins)), rates, color="tab:red")
        for bar, b in zip(bars, bins):
            axis.annotate(f"n={b['attempted']}", (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                          ha="center", va="bottom", fontsize=7)
        axis.set_xticks(range(len(bins)), [_label(b["low"], b["high"]) for b in bins], fontsize=7)
        axis.set_xlabel(name)
        axis.set_ylim(0, 1.05)
    axes[0].set_ylabel("fall rate")
    figure.suptitle(f"falls by command region ({title}: {regions['falls']} of {regions['attempted']} episodes, "
                    f"{100 * regions['fall_rate']:.1f} %)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
