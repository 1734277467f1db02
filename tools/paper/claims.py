"""Paper claims computed from results: one record per claim, and a summary of a figure over seeds.

Every ``results/<figure>.json`` carries a ``claims`` list of records made by :func:`claim`. A
record says what the paper reports, what this project measured, and whether the claim holds;
``holds`` is always computed from the measured numbers by the caller, never written by hand.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Iterable, Sequence

import numpy as np

CLAIM_KEYS = ("name", "paper", "ours", "holds")
NEEDS_RERUN = "needs rerun"  # the ``status`` of a claim whose data the committed run did not record
# Where a threshold comes from: the paper's number, the paper's words, or ours (the record then says why).
THRESHOLD_SOURCES = ("the paper's number", "the paper's words", "ours")


def claim(name: str, paper: str, ours: float | str, holds: bool, detail: str = "", threshold: str = "",
          previous: dict | None = None) -> dict:
    """One claim: ``paper`` is the paper's statement or figure, ``ours`` the measured value.

    ``threshold`` says where the pass mark comes from (it starts with one of THRESHOLD_SOURCES);
    ``previous`` is the result of the claim's earlier definition (:func:`previous_definition`) when
    the measure changed.
    """
    if not name:
        raise ValueError("a claim needs a name")
    if isinstance(ours, (float, np.floating)) and not math.isfinite(float(ours)):
        raise ValueError(f"claim {name!r}: measured value is {ours}; the experiment produced no number")
    if threshold and not threshold.startswith(THRESHOLD_SOURCES):
        raise ValueError(f"claim {name!r}: threshold source {threshold!r} must start with one of {THRESHOLD_SOURCES}")
    record = {
        "name": name,
        "paper": paper,
        "ours": float(ours) if isinstance(ours, (int, float, np.integer, np.floating)) else str(ours),
        "holds": bool(holds),
    }
    if detail:
        record["detail"] = detail
    if threshold:
        record["threshold"] = threshold
    if previous:
        record["previous_definition"] = previous
    return record


def needs_rerun(name: str, paper: str, missing: str, threshold: str = "", previous: dict | None = None) -> dict:
    """A claim whose measure needs data the run did not record: it does not hold until rerun, and says so."""
    record = claim(name, paper, NEEDS_RERUN, False, f"{NEEDS_RERUN}: {missing}", threshold, previous)
    record["status"] = NEEDS_RERUN
    return record


def previous_definition(record: dict, reason: str) -> dict:
    """The earlier definition's result of a claim, kept beside the new one, with the reason it changed."""
    kept = {key: record[key] for key in ("name", "ours", "holds", "detail") if key in record}
    return {**kept, "reason_changed": reason}


def check_claims(claims: Iterable[dict], source: str = "results") -> list[dict]:
    """The claims list, or ValueError naming the first record that is not a claim."""
    checked = []
    for index, record in enumerate(claims):
        missing = [key for key in CLAIM_KEYS if key not in record]
        if missing:
            raise ValueError(f"{source}: claim {index} lacks {missing}; build claims with tools.paper.claims.claim()")
        if not isinstance(record["holds"], bool):
            raise ValueError(f"{source}: claim {record['name']!r} has holds={record['holds']!r}, not a bool")
        checked.append(record)
    return checked


def over_seeds(values: Sequence[float]) -> dict:
    """Mean, sample standard deviation, min, max and count of one figure over seeds."""
    array = np.asarray(values, dtype=float)
    if array.size == 0:
        raise ValueError("no seeds to summarise")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"non-finite value over seeds: {array.tolist()}")
    return {
        "mean": float(array.mean()),
        "std": float(array.std(ddof=1)) if array.size > 1 else 0.0,
        "min": float(array.min()),
        "max": float(array.max()),
        "n": int(array.size),
    }


def claim_lines(claims: Iterable[dict]) -> list[str]:
    """One printable line per claim: HOLDS or FAILS, the name, the measured value and how it was computed."""
    lines = []
    for record in claims:
        ours = record["ours"]
        value = f"{ours:.4g}" if isinstance(ours, float) else str(ours)
        verdict = "RERUN" if record.get("status") == NEEDS_RERUN else "HOLDS" if record["holds"] else "FAILS"
        lines.append(f"{verdict}  {record['name']}: {value}  {record.get('detail', '')}")
    return lines


def write_result(result: dict, path: pathlib.Path) -> None:
    """Write one figure's result JSON (with its provenance block) after checking its claims; print the claims."""
    from tools.pipeline import provenance

    check_claims(result.get("claims", []), str(path))
    provenance.write_json(result, path, seeds=result.get("seeds"))
    print("\n".join(claim_lines(result.get("claims", []))))
