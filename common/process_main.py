"""The skeleton both process entry points share: URL check, stop flag, the guarded run, exit codes."""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable
from typing import Any, Protocol

from common.lcm_url import multicast_self_test, overridden_environment_note, resolve_lcm_url
from common.link_profile import with_receive_buffer
from common.stop_flag import StopFlag

EXIT_OK, EXIT_FELL, EXIT_STARTUP_FAILED, EXIT_RUN_FAILED = 0, 1, 2, 3
# PyOpenGL, imported by mujoco when MUJOCO_GL=egl or osmesa, logs at INFO that its optional C
# accelerator is missing ("No OpenGL_accelerate module loaded"); the processes log at INFO.
QUIET_LOGGERS = ("OpenGL",)


class Loop(Protocol):
    """A process loop: runs for a duration and owns an LCM link."""

    link: Any

    def run(self, duration_s: float | None) -> Any:
        """Run and return the loop's statistics."""


def configure_logging(process_name: str) -> None:
    """INFO logging prefixed with the process name, without third-party notices at INFO."""
    logging.basicConfig(level=logging.INFO, format=f"{process_name}: %(message)s")
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)


def say(text: str) -> None:
    """One line of process output, flushed (the launcher shows it live)."""
    print(text, flush=True)


def checked_url(lcm_url: str | None, profile_url: str | None, receive_buffer_bytes: int | None) -> str | None:
    """The URL to use (command line, profile, $LCM_DEFAULT_URL, default), self-tested; None after saying why not."""
    note = overridden_environment_note(lcm_url, profile_url)
    if note is not None:
        say(note)
    url = resolve_lcm_url(lcm_url, profile_url)
    if receive_buffer_bytes is not None:
        url = with_receive_buffer(url, receive_buffer_bytes)
    ok, message = multicast_self_test(url)
    if not ok:
        say(message)
        return None
    return url


def installed_stop_flag() -> StopFlag:
    """A stop flag that SIGINT and SIGTERM now set."""
    stop = StopFlag()
    stop.install()
    return stop


def run_loop(name: str, loop: Loop, duration_s: float | None, stop: StopFlag,
             report: Callable[[Any], str]) -> Any | None:
    """Run ``loop``, close its link, say why it stopped and its report; None after an error (reported)."""
    try:
        stats = loop.run(duration_s)
    except Exception:  # noqa: BLE001 - report any failure of the run with its traceback, then exit non-zero
        say(f"{name}: error during the run:\n" + traceback.format_exc())
        return None
    finally:
        loop.link.close()
    if stop():
        say(f"{name}: stopped by {stop.signal_name}")
    say(report(stats))
    return stats
