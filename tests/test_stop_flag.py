"""The stop flag's deferred block: SIGINT and SIGTERM are held back inside it and delivered right after,
through libc (the fast path) exactly as through ``signal.pthread_sigmask`` (the reference)."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from common import stop_flag
from common.stop_flag import STOP_SIGNALS, StopFlag, deferred_reference

BLOCKS = {"libc": StopFlag.deferred, "reference": deferred_reference}


@pytest.fixture
def flag():
    """A StopFlag installed for the test; the previous handlers come back afterwards."""
    previous = {number: signal.getsignal(number) for number in STOP_SIGNALS}
    installed = StopFlag()
    installed.install()
    yield installed
    for number, handler in previous.items():
        signal.signal(number, handler)


def _blocked() -> set[int]:
    """The signals this thread blocks now."""
    return {int(number) for number in signal.pthread_sigmask(signal.SIG_BLOCK, [])}


def _signal_this_thread(number: int) -> None:
    """Send ``number`` to this thread (a signal to the process may go to another thread, e.g. pytest-xdist's)."""
    signal.pthread_kill(threading.get_ident(), number)


def test_the_fast_path_is_the_one_used_on_linux() -> None:
    if os.uname().sysname != "Linux":
        pytest.skip("the libc path is for Linux")
    assert stop_flag._LIBC_MASK is not None
    assert type(StopFlag.deferred()).__name__ == "_LibcDeferral"


@pytest.mark.parametrize("name", sorted(BLOCKS))
@pytest.mark.parametrize("number", sorted(STOP_SIGNALS))
def test_a_signal_inside_the_block_arrives_when_it_ends(flag: StopFlag, name: str, number: int) -> None:
    before = _blocked()
    with BLOCKS[name]():
        assert {int(n) for n in STOP_SIGNALS} <= _blocked()
        _signal_this_thread(number)
        assert not flag()
    assert flag.signal_name == signal.Signals(number).name
    assert _blocked() == before


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_nested_blocks_hold_the_signal_until_the_outer_one_ends(flag: StopFlag, name: str) -> None:
    before = _blocked()
    with BLOCKS[name]():
        with BLOCKS[name]():
            _signal_this_thread(signal.SIGINT)
        assert not flag() and int(signal.SIGINT) in _blocked()
    assert flag.signal_name == "SIGINT"
    assert _blocked() == before


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_an_exception_in_the_block_restores_the_mask(flag: StopFlag, name: str) -> None:
    before = _blocked()
    with pytest.raises(ZeroDivisionError), BLOCKS[name]():
        raise ZeroDivisionError
    assert _blocked() == before and not flag()


@pytest.mark.parametrize("name", sorted(BLOCKS))
def test_a_signal_blocked_before_the_block_stays_blocked_after_it(flag: StopFlag, name: str) -> None:
    signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGTERM])
    try:
        with BLOCKS[name]():
            pass
        assert int(signal.SIGTERM) in _blocked() and int(signal.SIGINT) not in _blocked()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGTERM])
