"""Trivial batch functions for the executor tests: importable by worker processes, and light to import."""

import os

BAD_JOB = 3


def square_batch(jobs: list[int]) -> list[tuple[int, int]]:
    """Each job's square, with the id of the process that computed it."""
    return [(job * job, os.getpid()) for job in jobs]


def failing_batch(jobs: list[int]) -> list[int]:
    """Raises on BAD_JOB, otherwise echoes the jobs."""
    if BAD_JOB in jobs:
        raise ValueError(f"job {BAD_JOB} is bad")
    return jobs


def short_batch(jobs: list[int]) -> list[int]:
    """A broken batch function: one result too few."""
    return jobs[:-1]


def dying_batch(jobs: list[int]) -> list[int]:
    """Its worker is killed on BAD_JOB, as the out-of-memory killer kills one (SIGKILL, no exception)."""
    if BAD_JOB in jobs:
        import signal  # noqa: PLC0415 - only the dying worker needs it

        os.kill(os.getpid(), signal.SIGKILL)
    return jobs
