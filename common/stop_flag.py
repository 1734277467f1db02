"""A stop request set by SIGINT or SIGTERM, checked by a process's loop between ticks.

Native solvers may take SIGINT over while they run (OSQP installs its own Ctrl-C handler for the
length of a solve and swallows the signal), so long native calls run inside ``deferred()``: the
stop signals are blocked there and delivered to this flag right after. That only works when no
other thread can take the signal meanwhile: LCM's receive thread blocks all signals, but the
worker threads a multi-threaded BLAS starts when numpy is imported do not. Process entry points
therefore call ``limit_native_threads()`` before importing numpy; one BLAS thread is also what
the small matrices of a 500 Hz loop on a shared 2-core machine want.

``deferred()`` wraps every simulation step of the robot loop (500 Hz) and every adapter tick, so it
must be cheap. ``signal.pthread_sigmask`` converts both masks to and from sets of ``Signals`` on
each call: a block cost 19 - 26 us on this 2-core VM under load, a tenth of a simulation tick. On
Linux the block calls libc's ``pthread_sigmask`` through ``ctypes`` with the stop set built once
(5 - 9 us a block, same host and load); ``deferred_reference()`` is the same block through
``signal.pthread_sigmask``, the fallback elsewhere and the reference ``tests/test_stop_flag.py``
holds it to.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import sys
from collections.abc import Iterator

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
SINGLE_THREAD_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
SIGSET_BYTES = 128  # sizeof(sigset_t) in glibc and musl (1024 signal bits)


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
    def deferred() -> contextlib.AbstractContextManager[None]:
        """Hold SIGINT and SIGTERM back during the block; they are delivered when it ends."""
        return _LibcDeferral() if _LIBC_MASK is not None else deferred_reference()


@contextlib.contextmanager
def deferred_reference() -> Iterator[None]:
    """``StopFlag.deferred`` through ``signal.pthread_sigmask`` (the fallback and the reference)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class _Sigset(ctypes.Structure):
    _fields_ = [("bits", ctypes.c_ubyte * SIGSET_BYTES)]


def _libc_mask():
    """(libc's pthread_sigmask, a reference to the stop signals as a sigset_t) on Linux, or None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        stop_set = _Sigset()
        if libc.sigemptyset(ctypes.byref(stop_set)) != 0:
            return None
        for number in STOP_SIGNALS:
            if libc.sigaddset(ctypes.byref(stop_set), int(number)) != 0:
                return None
        _KEPT.append(stop_set)  # the reference below must not outlive it
        return libc.pthread_sigmask, ctypes.byref(stop_set)  # no argtypes: a call then costs half
    except (OSError, AttributeError):
        return None


_KEPT: list = []
_LIBC_MASK = _libc_mask()


class _LibcDeferral:
    """The ``deferred`` block through libc: block the stop signals, then put the previous mask back."""

    __slots__ = ("_previous",)

    def __enter__(self) -> None:
        mask, stop_set = _LIBC_MASK
        previous = _Sigset()
        self._previous = previous
        if mask(signal.SIG_BLOCK, stop_set, ctypes.byref(previous)) != 0:
            raise OSError("pthread_sigmask refused to block SIGINT and SIGTERM")

    def __exit__(self, *_exception) -> None:
        _LIBC_MASK[0](signal.SIG_SETMASK, ctypes.byref(self._previous), None)
