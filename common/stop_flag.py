"""A stop request set by SIGINT or SIGTERM, checked by a process's loop between ticks.

Native solvers may take SIGINT over while they run (OSQP installs its own Ctrl-C handler for the
length of a solve and swallows the signal), so long native calls run inside ``deferred()``: the
stop signals are blocked there and delivered to this flag right after. That only works when no
other thread can take the signal meanwhile: LCM's receive thread blocks all signals, but the
worker threads a multi-threaded BLAS starts when numpy is imported do not. Process entry points
therefore call ``limit_native_threads()`` before importing numpy; one BLAS thread is also what
the small matrices of a 500 Hz loop on a shared 2-core machine want.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
SINGLE_THREAD_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def limit_native_threads() -> None:
    """One thread per numerical library unless the user chose otherwise; call before numpy is imported."""
    for name, value in SINGLE_THREAD_ENVIRONMENT.items():
        os.environ.setdefault(name, value)


class StopFlag:
    """Callable that turns true once SIGINT or SIGTERM arrived (after ``install``)."""

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def __call__(self) -> bool:
        return self.signal_name is not None

    def install(self) -> None:
        """Route SIGINT and SIGTERM to this flag (call from the main thread)."""
        for number in STOP_SIGNALS:
            signal.signal(number, self._handle)

    def _handle(self, number: int, _frame: object) -> None:
        """Signal handler: remember which signal asked to stop."""
        self.signal_name = signal.Signals(number).name

    @staticmethod
    @contextlib.contextmanager
    def deferred() -> Iterator[None]:
        """Hold SIGINT and SIGTERM back during the block; they are delivered when it ends."""
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
