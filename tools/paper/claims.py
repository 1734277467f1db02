"""Paper claims computed from results: one record per claim, and a summary of a figure over seeds.

Every ``results/<figure>.json`` carries a ``claims`` list of records made by :func:`claim`. A
record says what the paper reports, what this project measured, and whether the claim holds;
``holds`` is always computed from the measured numbers by the caller, never written by hand.
"""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Iterable, Sequence

import numpy as np

CLAIM_KEYS = ("name", "paper", "ours", "holds")


def claim(name: str, paper: str, ours: float | str, holds: bool, detail: str = "") -> dict:
    """One claim: ``paper`` is the paper's statement or figure, ``ours`` the measured value."""
    if not name:
        raise ValueError("a claim needs a name")
    if isinstance(ours, (float, np.floating)) and not math.isfinite(float(ours)):
        raise ValueError(f"claim {name!r}: measured value is {ours}; the experiment produced no number")
    record = {
        "name": name,
        "paper": paper,
        "ours": float(ours) if isinstance(ours, (int, float, np.integer, np.floating)) else str(ours),
        "holds": bool(holds),
    }
    if detail:
        record["detail"] = detail
    return record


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
        lines.append(f"{'HOLDS' if record['holds'] else 'FAILS'}  {record['name']}: {value}  {record.get('detail', '')}")
    return lines


def write_result(result: dict, path: pathlib.Path) -> None:
    """Write one figure's result JSON after checking its claims, and print the claims."""
    check_claims(result.get("claims", []), str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print("\n".join(claim_lines(result.get("claims", []))))
