"""The report's provenance check: which results were made by the shipped models, which are stale, which cannot say.

A result is *current* when every shipped model its run loaded still has the hash it ran on, *stale*
when one differs (or is gone), and has *no provenance* when it was written before runs recorded it
(``tools.pipeline.provenance``). A result named in ``ARCHIVED`` is kept on purpose as the "before" side
of a comparison on older models or code; it is listed as *archived*, with the reason, and is not
counted as stale. ``make report`` lists every ``results/*.json`` with its state; ``--strict`` makes it
exit non-zero unless every one is current or archived.
"""

from __future__ import annotations

import collections
from collections.abc import Mapping

from tools.pipeline import provenance

STATES = {"current": "current", "stale": "**STALE**", "none": "**no provenance** (run before provenance was recorded)",
          "archived": "archived"}
# results kept as the older side of a before/after comparison: name -> why it is kept
ARCHIVED = {"suite_before": "the guard before the load/slip change (commit f1fea12, the clipped models), kept for "
                            "the before/after table of docs/guard.md; results/suite.json is the current run"}
COMMIT_SHOWN = 10  # characters of the commit hash in the table


def state(name: str, data: Mapping, shipped: Mapping[str, str],
          archived: Mapping[str, str] = ARCHIVED) -> tuple[str, list[str]]:
    """(state, reasons) of one result: archived when named in ``archived``, else its provenance's staleness."""
    if name in archived:
        return "archived", [archived[name]]
    return provenance.staleness(data.get("provenance"), shipped)


def states(results: Mapping[str, dict], shipped: Mapping[str, str],
           archived: Mapping[str, str] = ARCHIVED) -> dict[str, tuple[str, list[str]]]:
    """(state, reasons) of every result by name."""
    return {name: state(name, data, shipped, archived) for name, data in results.items()}


def not_current(checked: Mapping[str, tuple[str, list[str]]]) -> list[str]:
    """Names of the results that are stale or have no provenance (archived ones are neither)."""
    return [name for name, (state_, _) in checked.items() if state_ not in ("current", "archived")]


def status_text(state: str) -> str:
    """Short text of a state for the figure status table."""
    return {"current": "provenance current", "stale": "**STALE** (models changed since the run)",
            "none": "no provenance (run before provenance was recorded)",
            "archived": "archived (an older run kept for comparison; see the provenance table)"}[state]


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
    counts = collections.Counter(state_ for state_, _ in checked.values())
    archived = f", {counts['archived']} archived" if counts["archived"] else ""
    lines = ["### Provenance", "",
             "Shipped models: " + ", ".join(f"`{path}` sha256 {digest[:12]}" for path, digest in shipped.items())
             + ". A result is stale when a shipped model it loaded has changed since its run "
             "(`python -m tools.paper.report --strict` exits non-zero unless every result is current or archived).",
             "", f"{counts['current']} of {len(results)} results current{archived}.", "",
             "| result | state | commit | seeds | models (sha256) | why |", "|---|---|---|---|---|---|"]
    lines += [_row(name, results[name], *checked[name]) for name in sorted(results)]
    return lines
