"""Compile, or load, every numba cache of the robot and the adapter once: ``python -m tools.operate.warm_caches``.

numba compiles a kernel the first time a process calls it and keeps the machine code on disk beside
its source (``__pycache__/*.nbi``, ``*.nbc``). Only the first run after a fresh clone, or after a
kernel's source changed, pays for the compilation, but it pays a lot: minutes on a shared 2-core
machine for the adapter's fused tick and the robot's walking kernels together. An adapter that
answers a lockstep robot loads its kernels before it listens, so a cold cache can keep it past the
launcher's start-up wait (``tools.operate.launch``: "the adapter did not start").

``make setup`` runs this once; the test session runs it before its workers start, so no test waits
on a compilation. With warm caches it takes a few seconds: loading the caches, standing a robot up
and walking it ``WARM_TICKS`` ticks (its walking kernels compile on first use). The script runs in a
fresh interpreter in the checkout it warms, so it also warms another checkout (the lockstep bench's).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import time

from common.stop_flag import SINGLE_THREAD_ENVIRONMENT

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
WARM_TICKS = 300  # walking ticks: several convex MPC solves and every leg kernel
WARM_TIMEOUT_S = 3600.0  # a cold cache compiles for 5 to over 15 min on this machine under load
WARM_SCRIPT = ("from adapter import kernels; kernels.request(); from robot_sim.simulation import build_simulation; "
               f"sim = build_simulation(seed=0); sim.reset(); [sim.step([0.0, 1.0, 0.0]) for _ in range({WARM_TICKS})]")


class WarmError(RuntimeError):
    """The warm-up script failed; the message holds the end of its output."""


def warm(root: str | os.PathLike = REPO_ROOT, timeout_s: float = WARM_TIMEOUT_S) -> float:
    """Run ``WARM_SCRIPT`` in a fresh interpreter in ``root``; the wall time it took, s."""
    start = time.monotonic()
    result = subprocess.run([sys.executable, "-c", WARM_SCRIPT], cwd=str(root), capture_output=True, text=True,
                            timeout=timeout_s, env={**os.environ, **SINGLE_THREAD_ENVIRONMENT})
    if result.returncode != 0:
        raise WarmError(f"warming the numba caches in {root} failed (exit {result.returncode}):\n"
                        f"{result.stdout[-2000:]}{result.stderr[-2000:]}")
    return time.monotonic() - start


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=str(REPO_ROOT), help="checkout to warm (default: this one)")
    args = parser.parse_args(argv)
    print(f"warm_caches: compiling or loading the numba caches in {args.root} (minutes the first time)", flush=True)
    try:
        elapsed = warm(args.root)
    except (WarmError, subprocess.TimeoutExpired) as error:
        print(f"warm_caches: {error}", file=sys.stderr)
        return 1
    print(f"warm_caches: done in {elapsed:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
