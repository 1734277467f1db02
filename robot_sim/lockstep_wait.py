"""The robot loop's lockstep exchange: at each lockstep point, wait for the adapter's answer (and the operator).

``LockstepWait`` is a part of ``robot_sim.robot_loop.RobotLoop`` (a mixin): the wait, with its
resends, misses, the adapter taken as gone, and operator sync. It uses the loop's link, stats,
config, clock-free answer bookkeeping (``_latest_answer``, ``_operator``, ``_adapter_absent``,
``_operator_absent``), ``_stop_requested`` and ``_log``; the loop's incoming handlers update them
while ``link.handle`` runs. Wall time is read only to bound the waits and for the wait figures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from robot_sim.lcm_bridge import mark_resent


class LockstepWait:
    """The lockstep wait of the robot loop (see the module docstring for what it expects of the loop)."""

    def _lockstep_wait(self, message, first: bool) -> None:
        """Wait for the answer to ``message``; resend on timeouts; count a miss when none comes."""
        stats, config = self.stats, self.config
        sequence, utime = message.sequence, message.utime
        stats.lockstep_points += 1
        if self._adapter_absent:
            self.link.handle(0.0)
            stats.misses += 1
            return
        resends = math.ceil(config.startup_wait_s / config.lockstep_timeout_s) if first else config.lockstep_resends
        waited = time.perf_counter()
        for attempt in range(resends + 1):
            if self._wait_for(lambda: self._ready(sequence, utime), config.lockstep_timeout_s):
                break
            if attempt < resends and not self._stop_requested():
                self.link.publish_state(mark_resent(message))
                stats.resends += 0 if first else 1
        if first:
            stats.startup_wait_s = time.perf_counter() - waited
        else:
            stats.lockstep_wait_s += time.perf_counter() - waited
        self._score_answer(sequence, utime)

    def _ready(self, sequence: int, utime: int) -> bool:
        """Whether the answer (and, when synced, the operator) for this lockstep point is in."""
        return self._latest_answer >= sequence and self._operator_synced(utime)

    def _operator_synced(self, utime: int) -> bool:
        """True unless operator sync is on and the operator has not caught up with ``utime``."""
        if not self.sync_operator or self._operator_absent:
            return True
        return self._operator is not None and self._operator.utime >= utime

    def _wait_for(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Handle messages until ``condition()`` or the timeout; returns the condition."""
        start_s = time.monotonic()
        deadline_s, poll_until_s = start_s + timeout_s, start_s + self.config.lockstep_poll_s
        while not condition():
            now_s = time.monotonic()
            if now_s >= deadline_s or self._stop_requested():
                return condition()
            self.link.handle(0.0 if now_s < poll_until_s else deadline_s - now_s)
        return True

    def _score_answer(self, sequence: int, utime: int) -> None:
        """Count the lockstep point as answered or missed, and notice a peer that went away."""
        stats = self.stats
        if self._latest_answer >= sequence:
            stats.answered += 1
            stats.consecutive_misses = 0
        else:
            stats.misses += 1
            stats.consecutive_misses += 1
            if stats.consecutive_misses >= self.config.max_consecutive_misses:
                self._adapter_absent = True
                self._log(f"no adapter answer for {stats.consecutive_misses} lockstep points: running on the "
                          f"operator command alone until a tape arrives")
        if not self._operator_synced(utime):
            stats.operator_late += 1
            self._operator_absent = True
            self._log("operator did not follow robot time: operator sync suspended until it sends again")
