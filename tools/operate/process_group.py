"""Child processes with prefixed live output and a bounded, escalating stop (SIGINT, SIGTERM, SIGKILL).

Used by the launcher, the two-process tests and the LCM benchmark. Each child runs in its own
process group so a terminal Ctrl-C reaches only the parent, which then stops the children in
order; ``ProcessGroup`` is a context manager that stops everything it started even when the
body raises.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from typing import TextIO

STOP_WAIT_S = 5.0  # per escalation step


class Child:
    """One child process whose output is collected and, optionally, echoed with a prefix."""

    def __init__(self, name: str, argv: Sequence[str], cwd: str | os.PathLike | None = None,
                 env: dict[str, str] | None = None, echo: TextIO | None = None):
        self.name = name
        self.argv = list(argv)
        self.lines: list[str] = []
        self._echo = echo
        self._lock = threading.Lock()
        self.process = subprocess.Popen(self.argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, bufsize=1,
                                        start_new_session=True)
        self._reader = threading.Thread(target=self._read, name=f"{name}-output", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        """Collect (and echo) the child's output until it closes."""
        for line in self.process.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))
            if self._echo is not None:
                self._echo.write(f"[{self.name}] {line}")
                self._echo.flush()

    @property
    def output(self) -> str:
        """Everything the child printed so far."""
        with self._lock:
            return "\n".join(self.lines)

    @property
    def returncode(self) -> int | None:
        """Exit status, or None while running."""
        return self.process.poll()

    def wait(self, timeout_s: float) -> int | None:
        """Wait up to ``timeout_s`` for the child to exit; its status or None."""
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        self._reader.join(timeout=1.0)
        return code

    def stop(self, wait_s: float = STOP_WAIT_S) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each with a bounded wait; returns the exit status."""
        for number in (signal.SIGINT, signal.SIGTERM):
            if self.returncode is not None:
                break
            self._signal(number)
            if self.wait(wait_s) is not None:
                break
        if self.returncode is None:
            self._signal(signal.SIGKILL)
            self.wait(wait_s)
        self._reader.join(timeout=1.0)
        return self.process.returncode

    def _signal(self, number: int) -> None:
        """Send ``number`` to the child alone (not its group, which it may share with helpers)."""
        try:
            self.process.send_signal(number)
        except ProcessLookupError:
            pass


class ProcessGroup:
    """Children started together and stopped together (last started, first stopped)."""

    def __init__(self, cwd: str | os.PathLike | None = None, env: dict[str, str] | None = None,
                 echo: TextIO | None = None):
        self.cwd, self.env, self.echo = cwd, env, echo
        self.children: dict[str, Child] = {}

    def start(self, name: str, argv: Sequence[str]) -> Child:
        """Start a child named ``name``."""
        child = Child(name, argv, self.cwd, self.env, self.echo)
        self.children[name] = child
        return child

    def stop_all(self, wait_s: float = STOP_WAIT_S) -> dict[str, int]:
        """Stop every child still running; returns each exit status."""
        for child in reversed(list(self.children.values())):
            child.stop(wait_s)
        return {name: child.returncode for name, child in self.children.items()}

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop_all()


def python_module(module: str, *args: str) -> list[str]:
    """argv running ``python -m module args`` with this interpreter."""
    return [sys.executable, "-u", "-m", module, *args]


def wait_for_line(child: Child, text: str, timeout_s: float) -> bool:
    """Poll the child's output until a line containing ``text`` appears (or it exits, or the timeout)."""
    deadline = time.monotonic() + timeout_s
    while True:
        if text in child.output:
            return True
        if child.returncode is not None or time.monotonic() >= deadline:
            return text in child.output
        time.sleep(0.05)
