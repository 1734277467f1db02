"""The one-line JSON summary a process prints at exit, and its parser."""

from __future__ import annotations

import json
from typing import Any


def summary_line(prefix: str, summary: dict[str, Any]) -> str:
    """The summary as one parseable line."""
    return prefix + json.dumps(summary, sort_keys=True)


def parse_summary(text: str, prefix: str) -> dict[str, Any] | None:
    """The last JSON summary after ``prefix`` in a process's output, or None."""
    for line in reversed(text.splitlines()):
        index = line.find(prefix)
        if index >= 0:
            return json.loads(line[index + len(prefix):])
    return None
