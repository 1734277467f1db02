"""The report's provenance check: which results were made by the shipped models, which are stale, which cannot say.

A result is *current* when every shipped model its run loaded still has the hash it ran on, *stale*
when one differs (or is gone), and has *no provenance* when it was written before runs recorded it
(``tools.pipeline.provenance``). ``make report`` lists every ``results/*.json`` with its state;
``--strict`` makes it exit non-zero unless every one is current.
"""

from __future__ import annotations

from collections.abc import Mapping

from tools.pipeline import provenance

STATES = {"current": "current", "stale": "**STALE**", "none": "**no provenance** (run before provenance was recorded)"}
COMMIT_SHOWN = 10  # characters of the commit hash in the table


def states(results: Mapping[str, dict], shipped: Mapping[str, str]) -> dict[str, tuple[str, list[str]]]:
    """(state, reasons) of every result by name."""
    return {name: provenance.staleness(data.get("provenance"), shipped) for name, data in results.items()}


def not_current(checked: Mapping[str, tuple[str, list[str]]]) -> list[str]:
    """Names of the results that are stale or have no provenance."""
    return [name for name, (state, _) in checked.items() if state != "current"]


def status_text(state: str) -> str:
    """Short text of a state for the figure status table."""
    return {"current": "provenance current", "stale": "**STALE** (models changed since the run)",
            "none": "no provenance (run before provenance was recorded)"}[state]


def _row(name: str, data: dict, state: str, reasons: list[str]) -> str:
    """One markdown row: result, state, commit, seeds, models, why."""
    block = data.get("provenance") or {}
    commit = (block.get("commit") or "")[:COMMIT_SHOWN] + (" (dirty)" if block.get("dirty") else "")
    models = ", ".join(f"{path.rsplit('/', 1)[-1]} {digest[:8]}" for path, digest in block.get("models", {}).items())
    why = "; ".join(reason for reason in reasons if reason != provenance.NO_PROVENANCE)
    seeds = block.get("seeds") if block else ""
    return f"| results/{name}.json | {STATES[state]} | {commit or '-'} | {seeds} | {models or '-'} | {why or '-'} |"


def section(results: Mapping[str, dict], shipped: Mapping[str, str]) -> list[str]:
    """The report's provenance section: the shipped model hashes and one row per result."""
    checked = states(results, shipped)
    lines = ["### Provenance", "",
             "Shipped models: " + ", ".join(f"`{path}` sha256 {digest[:12]}" for path, digest in shipped.items())
             + ". A result is stale when a shipped model it loaded has changed since its run "
             "(`python -m tools.paper.report --strict` exits non-zero unless every result is current).", "",
             f"{len(results) - len(not_current(checked))} of {len(results)} results current.", "",
             "| result | state | commit | seeds | models (sha256) | why |", "|---|---|---|---|---|---|"]
    lines += [_row(name, results[name], *checked[name]) for name in sorted(results)]
    return lines
