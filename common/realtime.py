"""Opt-in real-time scheduling for a process loop: SCHED_FIFO priority and CPU affinity, as robot controllers run.

Linux schedules a ``SCHED_FIFO`` thread ahead of every ordinary (``SCHED_OTHER``) thread: when
its socket wakes it, it runs at once instead of waiting for its turn behind other work on the
core. ``apply_realtime`` sets the policy on every thread the process has and, optionally, pins
the process to CPUs. It needs root or ``CAP_SYS_NICE``; when the OS refuses, ``RealtimeRefused``
says so and what to do.

The loop's own thread gets the priority asked for; the process's other threads (LCM's receive
thread, which takes each packet off the socket and wakes the loop through a pipe) get one above
it, as interrupt threads sit above the tasks they serve. At the same priority on the same CPU a
SCHED_FIFO loop that polls (the robot's lockstep wait) shuts its own receive thread out until it
sleeps: each lockstep answer then waited out the whole poll window, and lockstep ran at about
4.5x real time where it runs at about 8x with the receive thread above the loop (bench/HISTORY.md,
"Lockstep"). Threads started later inherit the loop's priority.
The kernel's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default)
keeps a runaway real-time loop from locking the machine.

With a priority, the process also holds a PM QoS request of 0 us on ``/dev/cpu_dma_latency`` for
as long as it runs (``hold_idle_latency``), as real-time Linux setups and cyclictest do: idle CPUs
then stay in their shallowest state (on this VM, polling instead of halting the vCPU), so a thread
woken by its socket or timer runs at once instead of after the CPU's exit from idle. On the 2-core
VM that is what takes the robot's real-time overruns on a quiet host from about 15 to about 3 per
second (bench/HISTORY.md, "The quiet host"); it costs the host the idle CPUs' power.
"""

from __future__ import annotations

import argparse
import os
import struct
import threading
from dataclasses import dataclass

TASKS_FOLDER = "/proc/self/task"
CPU_LATENCY_FILE = "/dev/cpu_dma_latency"  # PM QoS: the request lasts while the file stays open
_held_latency: list[int] = []  # file descriptors of this process's PM QoS requests, open until it exits
# --rt-priority defaults: the robot above the adapter, so a long policy solve never holds up the 500 Hz tick
ROBOT_RT_PRIORITY, ADAPTER_RT_PRIORITY = 50, 40
# the operator timeline beside the adapter, above it: a lockstep adapter with operator sync waits for its command
OPERATOR_RT_PRIORITY = 45
LOGGER_RT_PRIORITY = 30  # a recorder (lcm-logger) of a real-time or fast lockstep run: below the loops, above the host


class RealtimeRefused(RuntimeError):
    """The OS did not grant the requested scheduling (or the request was out of range)."""


@dataclass(frozen=True)
class RealtimeRequest:
    """What a process asks for: a SCHED_FIFO priority (None: unchanged) and CPUs (None: unchanged)."""

    priority: int | None = None
    cpus: frozenset[int] | None = None

    @property
    def wanted(self) -> bool:
        """Whether anything is asked for."""
        return self.priority is not None or self.cpus is not None


def add_realtime_arguments(parser: argparse.ArgumentParser, default_priority: int) -> None:
    """``--rt-priority [N]`` and ``--cpus LIST`` on a process's command line."""
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    parser.add_argument("--rt-priority", type=int, nargs="?", const=default_priority, default=None, metavar="N",
                        help=f"run under SCHED_FIFO priority N ({low}-{high}; {default_priority} when N is left "
                             f"out); needs root or CAP_SYS_NICE")
    parser.add_argument("--cpus", default=None, metavar="LIST",
                        help="pin the process to these CPUs, e.g. 1 or 0,1 (os.sched_setaffinity)")


def request_from_arguments(priority: int | None, cpus: str | None) -> RealtimeRequest:
    """The request of parsed ``--rt-priority`` and ``--cpus`` values, checked at once (the OS is asked
    and the calling thread put back); RealtimeRefused says what is wrong and what to do."""
    request = RealtimeRequest(priority, None if cpus is None else _parsed_cpus(cpus))
    if priority is not None:
        _set_fifo([0], priority)
        _undo([0])
    return request


def _parsed_cpus(text: str) -> frozenset[int]:
    """CPU numbers of a comma-separated list, each one the process may use."""
    try:
        cpus = frozenset(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise RealtimeRefused(f"--cpus {text!r} is not a comma-separated list of CPU numbers, e.g. 1 or 0,1") from None
    allowed = os.sched_getaffinity(0)
    if not cpus or not cpus <= allowed:
        raise RealtimeRefused(f"--cpus {text!r}: this process may run on CPUs {sorted(allowed)} only")
    return cpus


def apply_realtime(request: RealtimeRequest) -> str:
    """Apply ``request`` to every thread of this process; returns a one-line description.

    Raises RealtimeRefused, with what to do, when the priority is out of range or the OS refuses.
    """
    threads = sorted(int(name) for name in os.listdir(TASKS_FOLDER))
    if request.cpus is not None:
        for thread in threads:
            _for_live_thread(os.sched_setaffinity, thread, request.cpus)
    if request.priority is None:
        return "" if request.cpus is None else f"pinned to CPUs {sorted(request.cpus)}"
    _set_fifo(threads, request.priority)  # every thread: the range and the OS's consent checked, undone if refused
    loop_thread = threading.get_native_id()
    helpers = [thread for thread in threads if thread != loop_thread]
    helper_priority = min(request.priority + 1, os.sched_get_priority_max(os.SCHED_FIFO))
    _set_fifo(helpers, helper_priority)
    pinned = "" if request.cpus is None else f", pinned to CPUs {sorted(request.cpus)}"
    others = f", {len(helpers)} other thread(s) (LCM's receive thread) at {helper_priority}" if helpers else ""
    return f"SCHED_FIFO priority {request.priority} on the loop's thread{others}{pinned}; {hold_idle_latency()}"


def hold_idle_latency(path: str = CPU_LATENCY_FILE) -> str:
    """Hold a 0 us CPU wake-up latency request until this process exits; a description of the outcome.

    Not being able to is not an error (the loop still runs, its wake-ups are only slower): the text
    then says why and what it costs, and the caller prints it.
    """
    if _held_latency:
        return "idle CPUs already held at 0 us wake-up latency"
    try:
        descriptor = os.open(path, os.O_WRONLY)
    except OSError as error:
        return (f"could not hold {path} at 0 us ({error.strerror}): idle CPUs may wake late, so expect more "
                "overruns on a quiet host")
    try:
        os.write(descriptor, struct.pack("i", 0))
    except OSError as error:
        os.close(descriptor)
        return f"could not write {path} ({error.strerror}): idle CPUs may wake late"
    _held_latency.append(descriptor)
    return f"idle CPUs held at 0 us wake-up latency ({path})"


def _set_fifo(threads: list[int], priority: int) -> None:
    """SCHED_FIFO at ``priority`` for each thread (0: the calling one), or RealtimeRefused after undoing it."""
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        raise RealtimeRefused(f"--rt-priority {priority} is out of range: SCHED_FIFO priorities are {low} to {high}")
    try:
        for thread in threads:
            _for_live_thread(os.sched_setscheduler, thread, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as error:
        _undo(threads)
        raise RealtimeRefused(
            f"the OS refused SCHED_FIFO priority {priority} ({error.strerror}): run as root or give the "
            f"interpreter CAP_SYS_NICE (sudo setcap cap_sys_nice+ep $(readlink -f $(which python))), "
            f"or run without --rt-priority") from None


def _for_live_thread(call, thread: int, *args) -> None:
    """``call(thread, *args)``, skipping a thread that ended since it was listed."""
    try:
        call(thread, *args)
    except ProcessLookupError:
        pass


def _undo(threads: list[int]) -> None:
    """Put threads back under the ordinary policy after a partial failure."""
    for thread in threads:
        try:
            os.sched_setscheduler(thread, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass



def fifo_for_process(pid: int, priority: int) -> None:
    """SCHED_FIFO at ``priority`` for every thread of another (already started) process, e.g. lcm-logger,
    which has no --rt-priority of its own; RealtimeRefused after undoing it when the OS refuses."""
    tasks = f"/proc/{pid}/task"
    try:
        threads = sorted(int(name) for name in os.listdir(tasks))
    except FileNotFoundError:
        raise RealtimeRefused(f"process {pid} is gone ({tasks} does not exist)") from None
    _set_fifo(threads, priority)


def two_process_options(robot_priority: int, adapter_priority: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(robot, adapter) command-line options that run both under SCHED_FIFO, each pinned to a CPU of its own.

    The robot takes the last CPU this process may use and the adapter the first, so neither waits for
    the other's solve; on a one-CPU host both share it (priorities still order them).
    """
    allowed = sorted(os.sched_getaffinity(0))
    return (("--rt-priority", str(robot_priority), "--cpus", str(allowed[-1])),
            ("--rt-priority", str(adapter_priority), "--cpus", str(allowed[0])))
