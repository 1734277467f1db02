"""--rt-priority and --cpus of the robot and adapter processes: granted, and refused with what to do."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import time

import lcm
import pytest

from common.realtime import RealtimeRefused, RealtimeRequest, apply_realtime, request_from_arguments
from lcm_process_support import (REPO_ROOT, TEST_ENVIRONMENT, adapter_argv, private_url, require_multicast,
                                 robot_argv)

RUN_TIMEOUT_S = 60


def _run(argv: list[str], prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, *argv], cwd=REPO_ROOT, env=TEST_ENVIRONMENT, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S)


def test_a_priority_out_of_range_is_refused_naming_the_range() -> None:
    with pytest.raises(RealtimeRefused, match="--rt-priority 100 is out of range: SCHED_FIFO priorities are 1 to 99"):
        request_from_arguments(100, None)


@pytest.mark.parametrize("cpus, words", [("x", "not a comma-separated list"), ("4096", "may run on CPUs")])
def test_bad_cpu_lists_are_refused_with_the_allowed_ones(cpus: str, words: str) -> None:
    with pytest.raises(RealtimeRefused, match=words):
        request_from_arguments(None, cpus)


def test_fifo_is_refused_for_a_fast_mode_robot_that_never_sleeps() -> None:
    result = _run(robot_argv(private_url(), "fast", 0.2, "--rt-priority"))
    assert result.returncode == 2 and "--rt-priority is for --mode realtime or lockstep" in result.stdout


def test_no_request_changes_nothing() -> None:
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0))
    assert apply_realtime(RealtimeRequest()) == "" and not RealtimeRequest().wanted
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                    reason="needs root and setpriv to take CAP_SYS_NICE away from a child")
@pytest.mark.parametrize("process", ["robot", "adapter"])
def test_the_os_refusing_fifo_ends_start_up_with_the_fix(process: str) -> None:
    url = private_url()
    argv = robot_argv(url, "realtime", 0.2, "--rt-priority") if process == "robot" else adapter_argv(
        url, "--rt-priority", "--duration", "0.2")
    result = _run(argv, ("setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice"))
    assert result.returncode == 2, result.stdout + result.stderr
    assert "the OS refused SCHED_FIFO priority" in result.stdout and "CAP_SYS_NICE" in result.stdout


def _fifo_granted() -> bool:
    try:
        request_from_arguments(1, None)
    except RealtimeRefused:
        return False
    return True


@pytest.mark.skipif(not _fifo_granted(), reason="this host does not grant SCHED_FIFO to the test process")
def test_every_thread_of_a_process_with_an_lcm_receiver_gets_fifo_and_the_cpus() -> None:
    url = private_url()
    script = textwrap.dedent(f"""
        import os, threading, lcm
        from common.realtime import RealtimeRequest, apply_realtime
        handle = lcm.LCM({url!r})
        handle.subscribe("X", lambda channel, data: None)  # starts LCM's receive thread
        print(apply_realtime(RealtimeRequest(7, frozenset({{0}}))))
        me = threading.get_native_id()
        threads = [int(name) for name in os.listdir("/proc/self/task")]
        def policy(t):
            return os.sched_getscheduler(t), os.sched_getparam(t).sched_priority
        print(policy(me), sorted(policy(t) for t in threads if t != me),
              {{frozenset(os.sched_getaffinity(t)) for t in threads}})
    """)
    result = _run([sys.executable, "-c", script])
    assert result.returncode == 0, result.stderr
    described, threads = result.stdout.splitlines()
    assert described.startswith("SCHED_FIFO priority 7 on the loop's thread, 1 other thread(s) (LCM's receive "
                                "thread) at 8, pinned to CPUs [0]"), described
    # the loop at 7, LCM's receive thread one above it (so a polling loop cannot shut it out), both on CPU 0
    assert threads == f"({os.SCHED_FIFO}, 7) [({os.SCHED_FIFO}, 8)] {{frozenset({{0}})}}"


def test_a_polling_fifo_loop_gets_its_packets_without_sleeping() -> None:
    """The reason for the receive thread's higher priority: a SCHED_FIFO loop that polls LCM without
    sleeping, on one CPU with its receive thread, still sees a message another process sent."""
    if not _fifo_granted():
        pytest.skip("this host does not grant SCHED_FIFO to the test process")
    url = private_url()
    require_multicast(url)
    script = textwrap.dedent(f"""
        import os, select, time, lcm
        from common.realtime import RealtimeRequest, apply_realtime
        handle = lcm.LCM({url!r})
        got = []
        handle.subscribe("PING", lambda channel, data: got.append(time.monotonic()))
        cpu = max(os.sched_getaffinity(0))
        apply_realtime(RealtimeRequest(7, frozenset({{cpu}})))
        print("ready", flush=True)
        end = time.monotonic() + 3.0
        while not got and time.monotonic() < end:  # poll, never sleep
            if select.select([handle.fileno()], [], [], 0)[0]:
                handle.handle_timeout(0)
        print("received" if got else "nothing", flush=True)
    """)
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=REPO_ROOT,
                             env=TEST_ENVIRONMENT)
    try:
        assert child.stdout.readline().strip() == "ready"
        sender = lcm.LCM(url)
        for _ in range(20):  # a few, in case the first is sent before the poll starts
            sender.publish("PING", b"x")
            time.sleep(0.01)
        out, _ = child.communicate(timeout=10)
    finally:
        child.kill()
    assert out.strip() == "received"


@pytest.mark.skipif(not _fifo_granted(), reason="this host does not grant SCHED_FIFO to the test process")
def test_robot_and_adapter_run_under_fifo_when_asked() -> None:
    url = private_url()
    require_multicast(url)
    robot = _run(robot_argv(url, "realtime", 0.2, "--rt-priority", "--cpus", "0"))
    adapter = _run(adapter_argv(url, "--rt-priority", "30", "--duration", "0.3"))
    assert robot.returncode == 0 and adapter.returncode == 0, robot.stdout[-2000:] + adapter.stdout[-2000:]
    assert "robot: SCHED_FIFO priority 50 on" in robot.stdout and "pinned to CPUs [0]" in robot.stdout
    assert "adapter: SCHED_FIFO priority 30 on" in adapter.stdout


def test_the_idle_latency_request_is_held_open_or_said_why_not(tmp_path, monkeypatch) -> None:
    from common import realtime
    monkeypatch.setattr(realtime, "_held_latency", [])
    missing = realtime.hold_idle_latency(str(tmp_path / "no_such_device"))
    assert "could not hold" in missing and "wake late" in missing and realtime._held_latency == []
    stand_in = tmp_path / "cpu_dma_latency"  # a file takes the same 4-byte request the device does
    stand_in.write_bytes(b"")
    assert "held at 0 us" in realtime.hold_idle_latency(str(stand_in))
    assert stand_in.read_bytes() == b"\x00\x00\x00\x00" and len(realtime._held_latency) == 1
    assert "already held" in realtime.hold_idle_latency(str(stand_in))  # one request per process
    os.close(realtime._held_latency.pop())


@pytest.mark.skipif(not _fifo_granted() or not os.access("/dev/cpu_dma_latency", os.W_OK),
                    reason="needs SCHED_FIFO and a writable /dev/cpu_dma_latency")
def test_a_fifo_process_keeps_the_idle_cpus_shallow_while_it_runs() -> None:
    script = textwrap.dedent("""
        from common.realtime import RealtimeRequest, apply_realtime
        print(apply_realtime(RealtimeRequest(5, None)))
    """)
    result = _run([sys.executable, "-c", script])
    assert result.returncode == 0, result.stderr
    assert "idle CPUs held at 0 us wake-up latency (/dev/cpu_dma_latency)" in result.stdout.splitlines()[0]
