"""The suite as markdown: per case the planar cut of each adapting column, falls and the guard's engagement."""

from __future__ import annotations

COLUMNS = ("mpc", "mpc_unguarded", "mpc+finetune", "mpc+finetune_unguarded")


def _cell(cell: dict) -> str:
    """'cut % (falls)' of one cell."""
    cut = "-" if cell["cut_planar"] is None else f"{100 * cell['cut_planar']:+.0f}%"
    return cut + (f" ({cell['falls']}F)" if cell["falls"] else "")


def table(summary: dict, split: str) -> str:
    """One row per case of ``split``: passthrough's planar error, each column's cut, the guard's engagement."""
    lines = ["| case | passthrough planar m/s | " + " | ".join(COLUMNS) + " | engaged mpc / mpc+ft |",
             "|---" * (len(COLUMNS) + 3) + "|"]
    for name in summary["cases"][split]:
        cells = summary["cells"]
        base = cells[f"{name}/passthrough"]
        error = "-" if base["error_planar"] is None else f"{base['error_planar']:.4f}"
        engaged = " / ".join("-" if cells[f"{name}/{p}"]["engaged_fraction"] is None
                             else f"{100 * cells[f'{name}/{p}']['engaged_fraction']:.0f}%" for p in ("mpc", "mpc+finetune"))
        falls = f" ({base['falls']}F)" if base["falls"] else ""
        lines.append(f"| {name} | {error}{falls} | " + " | ".join(_cell(cells[f"{name}/{c}"]) for c in COLUMNS)
                     + f" | {engaged} |")
    return "\n".join(lines)
