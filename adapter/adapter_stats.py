"""Counters of one adapter process run and the summary it prints (a JSON line that tests parse)."""

from __future__ import annotations

import array
import collections
from collections.abc import Sequence
from typing import Any

import numpy as np

from adapter.answering import AnswerSchedule, Arrival
from common.summary import parse_summary as common_parse_summary, summary_line

SUMMARY_JSON_PREFIX = "adapter summary json: "
MS_PER_S = 1000.0
REJECTED_PREFIX = "rejected"


def _percentile(values: Sequence[float], percent: float) -> float | None:
    """Percentile, None when empty."""
    return float(np.percentile(values, percent)) if values else None


class AdapterStats:
    """Tick times, period jitter and message counters of the adapter loop."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.arrivals: collections.Counter[Arrival] = collections.Counter()
        # 8 bytes a value (a list of floats costs 32): a long run keeps every tick
        self.tick_ms = array.array("d")
        self.period_ms = array.array("d")
        self.overruns = 0
        self.operator_late = 0
        self.non_finite_tapes = 0
        self._last_publish_s: float | None = None
        self.final: dict[str, Any] = {}

    def record_tick(self, published_s: float, received_s: float) -> None:
        """One answered tick: state received at ``received_s``, tape published at ``published_s``."""
        tick_ms = (published_s - received_s) * MS_PER_S
        self.tick_ms.append(tick_ms)
        if tick_ms > self.period_s * MS_PER_S:
            self.overruns += 1
        if self._last_publish_s is not None:
            self.period_ms.append((published_s - self._last_publish_s) * MS_PER_S)
        self._last_publish_s = published_s

    @staticmethod
    def decode_errors(link: Any) -> int:
        """Messages that failed to decode, all channels."""
        return sum(count for (_, kind), count in link.bad_input.counts.items() if not kind.startswith(REJECTED_PREFIX))

    @staticmethod
    def rejected(link: Any) -> int:
        """Messages decoded but not used."""
        return sum(count for (_, kind), count in link.bad_input.counts.items() if kind.startswith(REJECTED_PREFIX))

    def finish(self, schedule: AnswerSchedule, link: Any) -> None:
        """Copy the schedule's and the link's counters at the end of the run."""
        self.final = {"sequence_gaps": schedule.sequence_gaps, "bad_messages": link.bad_input.by_channel(),
                      "bad_total": link.bad_input.total, "received": dict(link.received)}

    def as_dict(self) -> dict[str, Any]:
        """The summary as plain JSON-able values."""
        period_ms = self.period_s * MS_PER_S
        jitter = [abs(interval - period_ms) for interval in self.period_ms]
        return {
            "ticks": self.arrivals[Arrival.NEW_TICK] + self.arrivals[Arrival.RESTART],
            "repeats": self.arrivals[Arrival.REPEAT], "restarts": self.arrivals[Arrival.RESTART],
            "intermediate_states": self.arrivals[Arrival.INTERMEDIATE],
            "out_of_order": self.arrivals[Arrival.OUT_OF_ORDER],
            "tick_ms_p50": _percentile(self.tick_ms, 50), "tick_ms_p99": _percentile(self.tick_ms, 99),
            "period_ms_p50": _percentile(self.period_ms, 50), "period_jitter_ms_p50": _percentile(jitter, 50),
            "period_jitter_ms_p99": _percentile(jitter, 99), "overruns": self.overruns,
            "operator_late": self.operator_late, "non_finite_tapes": self.non_finite_tapes, **self.final,
        }

    def report(self) -> str:
        """Human summary line followed by the JSON line."""
        summary = self.as_dict()
        line = (f"adapter summary: {summary['ticks']} ticks, {summary['repeats']} repeats, {summary['restarts']} "
                f"restarts, tick p50 {summary['tick_ms_p50']} ms, bad messages {summary.get('bad_total', 0)} "
                f"{summary.get('bad_messages', {})}")
        return line + "\n" + summary_line(SUMMARY_JSON_PREFIX, summary)


def parse_summary(text: str) -> dict[str, Any] | None:
    """The JSON summary in an adapter process's output, or None."""
    return common_parse_summary(text, SUMMARY_JSON_PREFIX)
