"""A stop request set by SIGINT or SIGTERM, checked by a process's loop between ticks."""

from __future__ import annotations

import signal


class StopFlag:
    """Callable that turns true once SIGINT or SIGTERM arrived (after ``install``)."""

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def __call__(self) -> bool:
        return self.signal_name is not None

    def install(self) -> None:
        """Route SIGINT and SIGTERM to this flag (call from the main thread)."""
        for number in (signal.SIGINT, signal.SIGTERM):
            signal.signal(number, self._handle)

    def _handle(self, number: int, _frame: object) -> None:
        """Signal handler: remember which signal asked to stop."""
        self.signal_name = signal.Signals(number).name
