"""The operator watchdog's 60 s no-false-trip run, in a thread beside the other real-time tests.

A real-time robot alone with a light operator process (a dozen lines publishing at 50 Hz, the
cheapest live operator there is) for ``LIVE_S`` of real time; then the operator is SIGKILLed and the
same run must trip once, after it. The run is mostly waiting on the wall clock, so ``tests/conftest.py``
starts it (the ``live_operator_run`` fixture) at the first test of the real-time group and
``tests/test_operator_watchdog.py`` checks it as that group's last test; the tests in between run
meanwhile on their own private ports.
"""

from __future__ import annotations

import signal
import sys
import threading

from lcm_process_support import private_url, process_group, require_multicast, robot_argv
from tools.operate.process_group import ProcessGroup, wait_for_line

LIVE_S = 60.0  # this long with a live operator, then silence (issue 18)
OPERATOR_PERIOD_S = 0.02  # the light operator sends at 50 Hz, as the timeline and teleop do
WALL_TIMEOUT_S = 120.0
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


class LiveOperatorRun:
    """The run in a thread: ``result()`` waits for it and returns the robot's output (or raises what failed)."""

    def __init__(self) -> None:
        self.url = private_url()
        require_multicast(self.url)  # a skip here skips the test that asks for the run
        self._group: ProcessGroup | None = None
        self._output: str | None = None
        self._error: BaseException | None = None
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-operator-run", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            with process_group() as group:
                self._group = group
                if self._stopping.is_set():
                    return
                robot = group.start("robot", robot_argv(self.url, "realtime", LIVE_S + 1.5))
                operator = group.start("operator", [sys.executable, "-c", LIGHT_OPERATOR, self.url,
                                                    str(OPERATOR_PERIOD_S)])
                assert wait_for_line(robot, f"t={LIVE_S:6.2f} s", WALL_TIMEOUT_S + LIVE_S), robot.output[-3000:]
                operator.process.send_signal(signal.SIGKILL)  # silence from here: the watchdog must trip in this run
                assert robot.wait(WALL_TIMEOUT_S) == 0, robot.output[-3000:]
                self._output = robot.output
        except BaseException as error:  # handed to the test that checks the run
            self._error = error

    def result(self) -> str:
        """The robot's output once the run is over; what failed in the run is raised here."""
        self._thread.join(2 * WALL_TIMEOUT_S + LIVE_S)
        assert not self._thread.is_alive(), "the live-operator run did not finish"
        if self._error is not None:
            raise self._error
        return self._output

    def stop(self) -> None:
        """Stop the run's processes if it is still going (the session ends without its test) and wait for it."""
        self._stopping.set()
        if self._thread.is_alive() and self._group is not None:
            self._group.stop_all()
        self._thread.join(30.0)
