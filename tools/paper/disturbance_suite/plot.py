"""results/suite.png: per split, the planar error cut of each adapting column and the guard's engagement."""

from __future__ import annotations

import pathlib

import numpy as np

COLUMNS = ("mpc", "mpc_unguarded", "mpc+finetune", "mpc+finetune_unguarded")
COLOURS = {"mpc": "tab:blue", "mpc_unguarded": "tab:orange", "mpc+finetune": "tab:green",
           "mpc+finetune_unguarded": "tab:red"}
CLIP_PERCENT = 100  # cuts beyond +-100 % are drawn at the edge and labelled


def plot(summary: dict, path: pathlib.Path) -> None:
    """Two rows per split: planar error cut against passthrough (falls marked x) and engaged fraction after start-up."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = ("tuning", "validation")
    counts = [len(summary["cases"][s]) for s in splits]
    figure, axes = plt.subplots(2, 2, figsize=(7 + 0.55 * sum(counts), 9), squeeze=False,
                                gridspec_kw={"width_ratios": counts})
    width = 0.8 / len(COLUMNS)
    for c, split in enumerate(splits):
        names = summary["cases"][split]
        x = np.arange(len(names))
        for p, column in enumerate(COLUMNS):
            cells = [summary["cells"][f"{name}/{column}"] for name in names]
            cuts = [np.nan if cell["cut_planar"] is None else 100 * cell["cut_planar"] for cell in cells]
            offset = x + (p - (len(COLUMNS) - 1) / 2) * width
            colour = COLOURS[column]
            axes[0, c].bar(offset, np.clip(np.nan_to_num(cuts), -CLIP_PERCENT, CLIP_PERCENT), width, label=column,
                           color=colour)
            for x_bar, cut in zip(offset, cuts):
                if abs(np.nan_to_num(cut)) > CLIP_PERCENT:
                    axes[0, c].text(x_bar, np.sign(cut) * CLIP_PERCENT * 0.92, f"{cut:.0f}", fontsize=6, ha="center",
                                    rotation=90)
            falls = [i for i, cell in enumerate(cells) if cell["falls"]]
            axes[0, c].plot(offset[falls], np.zeros(len(falls)), "x", color=colour, ms=9, mew=2)
            if "unguarded" not in column:
                engaged = [np.nan if cell["engaged_fraction"] is None else 100 * cell["engaged_fraction"] for cell in cells]
                axes[1, c].bar(offset, engaged, width, label=column, color=colour)
        axes[0, c].axhline(25, color="k", ls=":", lw=1)
        axes[1, c].axhline(80, color="k", ls=":", lw=1)
        for r in range(2):
            axes[r, c].set_xticks(x, names, rotation=60, ha="right", fontsize=7)
            axes[r, c].grid(alpha=0.3)
        holds = ", ".join(f"{'ok' if record['holds'] else 'FAIL'}" for record in summary["claims_by_split"][split])
        axes[0, c].set_title(f"{split} (seeds {summary['seeds'][split]}): planar error cut, % (x: a fall)\n"
                             f"claims a-d, ft: {holds}", fontsize=9)
        axes[1, c].set_title(f"{split}: guard engaged after start-up, %", fontsize=9)
        axes[1, c].set_ylim(0, 105)
    axes[0, 0].set_ylim(-100, 100)
    axes[0, 1].set_ylim(-100, 100)
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
