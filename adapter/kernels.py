"""When the adapter's compiled kernels load: at once (the default), or in a background thread (the adapter process).

Importing numba and loading the first kernel from numba's on-disk cache take about a second here,
which would hold back an adapter's first tape. ``load_in_background()`` (called by
``adapter.adapter_process`` before it builds the policy, unless it answers a lockstep robot) makes ``request`` start a thread that imports
the kernels and loads every signature the tick uses; until it is done the framework policy ticks on
the numpy path, which the kernels equal to rounding (``tests/test_adapter_compiled.py``), and takes
the kernels over at the start of the first tick after. In-process runs keep the default, so a run
is the same sequence of operations every time.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from dataclasses import dataclass
from types import ModuleType

import numpy as np

LOADING_SWITCH_INTERVAL_S = 2e-4  # interpreter switch interval while the loader runs (Python's default: 5 ms)
_LOCK = threading.Lock()
_STATE: dict = {"background": False, "thread": None, "kernels": None, "error": None}


@dataclass(frozen=True)
class Kernels:
    """The kernel modules: MLP (estimate, inversion, history rows), RLS update, MPC build, QP warm start, harm guard."""

    mlp: ModuleType
    rls: ModuleType
    mpc: ModuleType
    warm: ModuleType
    guard: ModuleType
    tick: ModuleType


def load_in_background() -> None:
    """From now on ``request`` loads the kernels in a background thread instead of at once."""
    _STATE["background"] = True


def loads_at_once() -> bool:
    """Whether ``request`` loads the kernels at once (not in the background)."""
    return not _STATE["background"]


def request() -> Kernels | None:
    """The kernels if loaded; otherwise load them now, or (background mode) start loading them and return None."""
    with _LOCK:
        if _STATE["kernels"] is not None or _STATE["error"] is not None:
            return _STATE["kernels"]
        if not _STATE["background"]:
            _STATE["kernels"] = _load()
            return _STATE["kernels"]
        if _STATE["thread"] is None:
            _STATE["thread"] = threading.Thread(target=_load_in_thread, name="kernel-loader", daemon=True)
            _STATE["thread"].start()
        return None


def finish_loading() -> Kernels | None:
    """The kernels, loaded now: by waiting for the background loader (run at this thread's scheduling meanwhile),
    or in this thread when none started. For a lockstep robot, which waits for the first answer, so that every
    tick of the run is on the compiled path. None if loading failed (the numpy path then runs on)."""
    with _LOCK:
        thread = _STATE["thread"]
        if thread is None:
            _STATE["background"] = False  # nothing is loading: ``request`` below loads at once
    if thread is None:
        return request()
    _lend_scheduling(thread)
    thread.join()
    return _STATE["kernels"]


def _lend_scheduling(thread: threading.Thread) -> None:
    """Give the loader this thread's scheduling while this thread waits for it (it demoted itself)."""
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(thread.native_id, policy, param)
    except (AttributeError, OSError, TypeError):  # not Linux, not allowed, or already finished: it loads as it is
        pass


def _load_in_thread() -> None:
    """The background thread: load, or keep the error (the tick then stays on the numpy path) and say so."""
    started, log = time.perf_counter(), logging.getLogger("adapter")
    _demote()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(LOADING_SWITCH_INTERVAL_S)  # the loop gets the interpreter back within this
    try:
        kernels = _load()
    except Exception as error:  # noqa: BLE001 - any failure leaves the numpy path running, reported once
        log.warning("compiled kernels not loaded (%s); the numpy tick runs on", error)
        _STATE["error"] = error
        return
    finally:
        sys.setswitchinterval(interval)
    _STATE["kernels"] = kernels
    log.info("compiled kernels loaded in %.2f s (the numpy tick ran until then)", time.perf_counter() - started)


def _demote() -> None:
    """Run this thread under the ordinary scheduler, so a real-time tick always preempts it.

    A thread inherits its creator's SCHED_FIFO priority (``common.realtime``); the loader must not
    compete with the loop it serves. It keeps the loop's CPUs: on the robot's CPU a preempted loader
    holding the interpreter lock would stall the adapter until the robot yields (lockstep never does).
    Lowering one's own priority needs no permission.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # 0: this thread (Linux)
    except (AttributeError, OSError):  # not Linux: keep what it has
        pass


def _load() -> Kernels:
    """Import the kernel modules and run each once on small inputs of the tick's types (numba loads its cache)."""
    from adapter import guard_kernel, mlp_kernel, mpc_kernel, mpc_warm_kernel, rls_kernel, tick_kernel  # noqa: PLC0415

    kernels = Kernels(mlp_kernel, rls_kernel, mpc_kernel, mpc_warm_kernel, guard_kernel, tick_kernel)
    _warm(kernels)
    return kernels


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array`` as a read-only view, as the RLS filter hands out its weights."""
    view = array.view()
    view.flags.writeable = False
    return view


def _warm(kernels: Kernels) -> None:
    """Call every kernel with arguments of the types the tick passes (sizes do not matter to numba)."""
    vector, matrix = np.zeros(3), np.eye(3)
    layout = np.array([[3, 7, 0, 0, 3]], dtype=np.int64)  # one layer, 7 inputs (1 command and 1 contact row), 3 out
    net = (np.ones(21), np.zeros(3), np.ones(3), np.zeros(3), layout, 1e-5)
    correction = _read_only(np.zeros((4, 3)))  # psi and the bias feature
    kernels.mlp.estimate(np.zeros(7), *net, matrix, vector, correction, True, False)
    kernels.mlp.command_offset(np.zeros(7), np.ones((3, 3)), vector, vector, np.ones(3), 1, *net, matrix, vector,
                               correction, True, False, 0.01, 1e-3, False)
    kernels.mlp.sample_rows(np.arange(10) * 0.01, 0.09, 1, 100.0, 1e-4)
    # one history row of 3 commands (as 7 inputs: 3 commands, 4 contacts) in a history of 3 states
    kernels.tick.mlp_passes(np.arange(3) * 0.01, 0.02, 0, 100.0, 1e-4, matrix, np.zeros((3, 4)), matrix, vector,
                            vector, np.ones(3), 1, True, 3, True, 3.0, np.ones((3, 3)), *net, matrix, vector, correction,
                            True, False, 0.01, 1e-3, False, np.zeros(4), np.zeros(3))
    sides, rows = np.zeros(6, dtype=np.int64), np.vstack([matrix, matrix])
    factor = kernels.warm.hessian_factor(np.eye(3))
    kernels.warm.warm_solve(factor, vector, rows, -np.ones(6), np.ones(6), kernels.warm.shifted_sides(sides, 1, 3),
                            np.zeros(6, dtype=np.bool_), 2)
    kernels.warm.active_sides(rows, vector, -np.ones(6), np.ones(6))
    for has_factor in (False, True):  # a new G, then its factor kept
        kernels.tick.mpc_step(matrix, vector, matrix, matrix, vector, np.ones(3), np.ones(3), False, np.ones(3), 3,
                              np.eye(3), np.eye(3), has_factor, rows, sides, 1, np.zeros(6, dtype=np.bool_), 2,
                              np.zeros(3), np.zeros(6), np.zeros(6), np.zeros(6, dtype=np.int64))
    # learning: a 3-error embedding of one delay, DMDc features z and du (6), MLP features 4, a one-step MPC
    kernels.tick.learn_step(matrix, matrix, 2, vector, np.zeros((1, 3)), True, vector, vector, True, np.zeros((6, 3)),
                            np.eye(6), 1e5, 1e-3, 100.0, np.zeros(6), True, np.ones(4), vector, np.zeros((4, 3)),
                            np.eye(4), 1e5, 1e-3, 100.0, np.zeros(6), matrix, matrix, 1, np.zeros((3, 3)),
                            np.zeros((3, 3)), np.zeros(6))
    counters = np.zeros(5, dtype=np.int64)  # the guard's rings: 2 ticks of 3 offsets, 1 attitude row
    kernels.guard.guard_measures(vector, np.ones(3), 0.0, vector, matrix, vector, np.zeros((2, 3)), np.zeros(2),
                                 np.zeros((1, 2)), np.zeros(2), counters, 0.5, 0.01, 0.2, np.zeros(8))
    kernels.guard.slip_acceleration(matrix, vector, 0.2)
    kernels.guard.ramp_and_scale(0.5, 0.04, matrix)
    kernels.guard.scale_tape(matrix, vector)
