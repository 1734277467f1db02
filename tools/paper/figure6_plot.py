"""Figure 6's plot: error curves without and with adaptation per operating point, and the post-kick error per case.

Drawn by ``tools.paper.figure6.run`` from the in-process curves of one seed and the per-seed tables
(in process and over LCM) into ``results/impulse.png``.
"""

from __future__ import annotations

import pathlib

from tools.paper.figure6_claims import CASES
from tools.pipeline.impulse_protocol import OPERATING_POINTS


def plot(curves: dict, tables: dict, seed: int, path: pathlib.Path) -> None:
    """Top: error curves without and with adaptation (seed ``seed``, in process); bottom: means over seeds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = list(OPERATING_POINTS)
    figure, axes = plt.subplots(3, len(points), figsize=(5.2 * len(points), 9), squeeze=False)
    colours = {"without": "tab:blue", "free": "tab:orange", "paper": "tab:green"}
    for column, point in enumerate(points):
        t, error = curves[(point, "without", seed)]
        axes[0, column].plot(t, error, lw=0.8, color=colours["without"])
        axes[0, column].set_title(f"{point}: without adaptation")
        for case in ("free", "paper"):
            t, error = curves[(point, case, seed)]
            axes[1, column].plot(t, error, lw=0.8, color=colours[case], label=f"{case} form")
        axes[1, column].set_title(f"{point}: with adaptation (mpc)")
        axes[1, column].legend(loc="upper right")
        axes[1, column].sharey(axes[0, column])
        axes[1, column].set_xlabel("time (s)")
        _bars(axes[2, column], tables, point, colours)
    axes[0, 0].set_ylabel("error along the kick (m/s)")
    axes[1, 0].set_ylabel("error along the kick (m/s)")
    axes[2, 0].set_ylabel("post-kick error, mean over seeds (m/s)")
    figure.suptitle(f"Figure 6, impulse rejection (curves: seed {seed}, in process; bars: mean and spread over seeds)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)


def _bars(axes, tables: dict, point: str, colours: dict) -> None:
    """Mean post-kick error per case, in process and over the wire, with min-max whiskers."""
    width = 0.8 / len(tables)
    for offset, path in enumerate(tables):
        for index, case in enumerate(CASES):
            summary = tables[path][point][case]["post_kick_error"]
            if summary is None:
                continue
            x = index + (offset - (len(tables) - 1) / 2) * width
            axes.bar(x, summary["mean"], width * 0.9, color=colours[case], alpha=1.0 if offset == 0 else 0.5,
                     yerr=[[summary["mean"] - summary["min"]], [summary["max"] - summary["mean"]]], capsize=3)
    axes.set_xticks(range(len(CASES)), CASES)
    axes.set_title(f"{point}: " + " | ".join(f"{p} {'solid' if i == 0 else 'light'}" for i, p in enumerate(tables)))
    axes.grid(alpha=0.3, axis="y")
