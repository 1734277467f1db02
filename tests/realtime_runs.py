"""The two long real-time runs, each in a thread beside the tests of one group.

- ``live_operator``: the operator watchdog's no-false-trip run (issue 18): a real-time robot alone
  with a light operator process (a dozen lines publishing at 50 Hz, the cheapest live operator there
  is) for ``LIVE_S`` of real time; then the operator is SIGKILLed and the same run must trip once.
- ``repeated_kills``: the adapter SIGKILLed every ``KILL_PERIOD_S`` of robot time for ``KILLS_RUN_S``
  and a new one started at once, under a real-time robot.

Both are mostly waiting on the wall clock. ``tests/conftest.py`` starts them (the fixtures
``live_operator_run`` and ``repeated_kill_run``) at the first test of their group (``BESIDE_RUNS_MODULES``
there); their tests, in tests/test_operator_watchdog.py and tests/test_adapter_kill.py, are that
group's last and check them. The tests in between run meanwhile on their own private ports.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from lcm_process_support import (SeenState, StateWatcher, adapter_argv, private_url, process_group, require_multicast,
                                 robot_argv, timeline_argv)
from tools.operate.process_group import ProcessGroup, wait_for_line

LIVE_S = 60.0  # the live-operator run: this long with a live operator, then silence
OPERATOR_PERIOD_S = 0.02  # the light operator sends at 50 Hz, as the timeline and teleop do
LIVE_WALL_TIMEOUT_S = 120.0
LIGHT_OPERATOR = """
import sys, time
import lcm
from lcm_types.cheetah_lcm import velocity_command_t
handle, message = lcm.LCM(sys.argv[1]), velocity_command_t()
message.command = [0.0, 0.3, 0.0]
next_s = time.monotonic()
while True:
    message.sequence += 1
    handle.publish("operator_command", message.encode())
    next_s += float(sys.argv[2])
    time.sleep(max(0.0, next_s - time.monotonic()))
"""
KILL_PERIOD_S = 3.0
KILLS_RUN_S = 30.0
KILLS_WALL_TIMEOUT_S = 120.0  # start-up and 30 s of robot time on a loaded host, beside the other real-time runs


class BackgroundRun:
    """``scenario(register)`` in a thread; ``result()`` waits for it and returns its value or raises what it raised.

    The scenario calls ``register(group)`` with its process group, so ``stop()`` can end it early."""

    def __init__(self, name: str, scenario: Callable[[Callable[[ProcessGroup], None]], object], timeout_s: float):
        self.name, self.timeout_s = name, timeout_s
        self._group: ProcessGroup | None = None
        self._value: object = None
        self._error: BaseException | None = None
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(scenario,), name=name, daemon=True)
        self._thread.start()

    def _register(self, group: ProcessGroup) -> None:
        self._group = group
        if self._stopping.is_set():
            group.stop_all()

    def _run(self, scenario) -> None:
        try:
            self._value = scenario(self._register)
        except BaseException as error:  # handed to the test that checks the run
            self._error = error

    def result(self) -> object:
        """The scenario's value once it is over; what failed in it is raised here."""
        self._thread.join(self.timeout_s)
        assert not self._thread.is_alive(), f"the background run {self.name} did not finish in {self.timeout_s:g} s"
        if self._error is not None:
            raise self._error
        return self._value

    def stop(self) -> None:
        """End the run's processes if it is still going (the session ends without its test) and wait for it."""
        self._stopping.set()
        if self._thread.is_alive() and self._group is not None:
            self._group.stop_all()
        self._thread.join(30.0)


def live_operator(register: Callable[[ProcessGroup], None]) -> str:
    """The live-operator run; returns the robot's output."""
    url = private_url()
    with process_group() as group:
        register(group)
        robot = group.start("robot", robot_argv(url, "realtime", LIVE_S + 1.5))
        operator = group.start("operator", [sys.executable, "-c", LIGHT_OPERATOR, url, str(OPERATOR_PERIOD_S)])
        assert wait_for_line(robot, f"t={LIVE_S:6.2f} s", LIVE_WALL_TIMEOUT_S + LIVE_S), robot.output[-3000:]
        operator.process.send_signal(signal.SIGKILL)  # silence from here: the watchdog must trip in this very run
        assert robot.wait(LIVE_WALL_TIMEOUT_S) == 0, robot.output[-3000:]
        return robot.output


@dataclass(frozen=True)
class KillsRun:
    """What the repeated-kill run saw: the robot's exit status and output, every state, the robot times of the kills."""

    code: int | None
    output: str
    states: list[SeenState]
    kill_times_s: list[float]


def wait_for_robot_time(watcher: StateWatcher, t_s: float, deadline: float) -> None:
    """Until the watcher has seen a state at robot time ``t_s`` (or the monotonic ``deadline``)."""
    while watcher.latest_time_s < t_s and time.monotonic() < deadline:
        time.sleep(0.02)
    assert watcher.latest_time_s >= t_s, "robot states stopped arriving"


def repeated_kills(register: Callable[[ProcessGroup], None]) -> KillsRun:
    """SIGKILL the adapter every KILL_PERIOD_S of robot time and start a new one at once."""
    url = private_url()
    watcher = StateWatcher(url)
    deadline = time.monotonic() + KILLS_WALL_TIMEOUT_S
    kill_times = []
    try:
        with process_group() as group:
            register(group)
            adapter = group.start("adapter_0", adapter_argv(url))
            group.start("operator", timeline_argv(url))
            robot = group.start("robot", robot_argv(url, "realtime", KILLS_RUN_S))
            for number in range(1, round(KILLS_RUN_S / KILL_PERIOD_S)):
                wait_for_robot_time(watcher, number * KILL_PERIOD_S, deadline)
                adapter.process.kill()
                kill_times.append(watcher.latest_time_s)
                adapter = group.start(f"adapter_{number}", adapter_argv(url))
            code = robot.wait(max(1.0, deadline - time.monotonic()))
    finally:
        watcher.close()
    return KillsRun(code, robot.output, watcher.states, kill_times)


RUNS = {  # fixture name: (scenario, how long its test waits for it at most)
    "live_operator_run": (live_operator, 2 * LIVE_WALL_TIMEOUT_S + LIVE_S),
    "repeated_kill_run": (repeated_kills, KILLS_WALL_TIMEOUT_S + 60.0),
}


def start(fixture_name: str) -> BackgroundRun:
    """Start the run behind ``fixture_name`` (skipping, with the fix, when multicast does not work here)."""
    require_multicast(private_url())
    scenario, timeout_s = RUNS[fixture_name]
    return BackgroundRun(fixture_name, scenario, timeout_s)
