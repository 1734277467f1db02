"""Deadlines for the real-time robot loop, on a clock the driver passes in (no clock read here).

Tick k is due to finish by ``start + (k + 1) * period``. A tick that finishes late is an overrun;
the next ticks then run back to back to catch up, but never more than ``max_catch_up_ticks``
behind: beyond that the grid is moved to now and the lost time is counted, as
Cheetah-Software's PeriodicTask does.

An overrun has two possible causes, and the stats tell them apart. A tick whose own compute, from
its start to its finish, took longer than a period is a ``runtime_overrun``: the code is too slow.
Any other overrun started late, because the wait before it woke late (a host stall) or because it
is catching up after one. ``late_events`` counts runs of consecutive overruns, so one 15 ms stall
that makes eight ticks late counts as eight overruns but one event.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PacingStats:
    """What the pacer counted."""

    overruns: int = 0  # ticks that finished after their deadline
    dropped_ticks: int = 0  # whole periods given up when the catch-up limit was hit
    worst_lateness_s: float = 0.0  # largest finish time past a deadline
    runtime_overruns: int = 0  # ticks whose own compute took longer than a period
    late_events: int = 0  # runs of consecutive overrun ticks (a stall and its catch-up count once)
    worst_runtime_s: float = 0.0  # longest tick compute


class DeadlinePacer:
    """Monotonic deadline grid with capped catch-up."""

    def __init__(self, period_s: float, max_catch_up_ticks: int):
        if period_s <= 0.0:
            raise ValueError(f"period must be positive, got {period_s} s")
        if max_catch_up_ticks < 1:
            raise ValueError(f"max_catch_up_ticks must be at least 1, got {max_catch_up_ticks}")
        self.period_s = period_s
        self.max_catch_up_ticks = max_catch_up_ticks
        self.stats = PacingStats()
        self.deadline_s = 0.0
        self._previous_overran = False

    def start(self, now_s: float) -> None:
        """Put the first deadline one period after ``now_s``."""
        self.deadline_s = now_s + self.period_s

    def finish_tick(self, now_s: float, started_s: float | None = None) -> tuple[float, bool]:
        """Record a tick finished at ``now_s`` (begun at ``started_s`` when given).

        Returns (time to start the next tick, overran).
        """
        lateness_s = now_s - self.deadline_s
        overran = lateness_s > 0.0
        stats = self.stats
        if started_s is not None:
            runtime_s = now_s - started_s
            stats.worst_runtime_s = max(stats.worst_runtime_s, runtime_s)
            stats.runtime_overruns += runtime_s > self.period_s
        if overran:
            stats.overruns += 1
            stats.late_events += not self._previous_overran
            stats.worst_lateness_s = max(stats.worst_lateness_s, lateness_s)
        self._previous_overran = overran
        if lateness_s > self.max_catch_up_ticks * self.period_s:
            dropped = int(lateness_s // self.period_s)
            self.stats.dropped_ticks += dropped
            self.deadline_s += dropped * self.period_s
        start_next_s = self.deadline_s
        self.deadline_s += self.period_s
        return start_next_s, overran
