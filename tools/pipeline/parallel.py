"""Fan jobs out to worker processes in chunks: a process pool on this machine, or a Ray cluster.

    results = run_jobs(run_episode_batch, jobs, workers=4)                # multiprocessing, spawn
    results = run_jobs(run_episode_batch, jobs, ray_address="local")      # a Ray instance started here
    results = run_jobs(run_episode_batch, jobs, ray_address="HEAD:6379")  # an existing Ray cluster

Jobs are grouped into chunks of consecutive jobs (by default a whole number of about equal chunks
per worker slot, so no slot is left with the tail); each worker task calls the batch function once
on a chunk (a list of jobs) and returns one result per job, so a worker process runs several
episodes per task. Results come back in job order whichever backend ran them, and every worker
process runs with one BLAS/OpenMP thread (Ray's default), so the same jobs give the same numbers
on either backend. Ray is optional and imported only when an address is given.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import importlib
import math
import multiprocessing
import os
import pickle
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

LOCAL_RAY = "local"
CHUNKS_PER_WORKER = 4  # chunks queued per worker slot: keeps the slots busy to the end
MAX_CHUNK_SIZE = 16  # jobs per chunk at most, so progress still moves on small clusters
RAY_MISSING = "--ray needs the optional Ray extra: pip install -e '.[cluster]'"
# One thread per worker process, as Ray sets for a task of one CPU: no oversubscription, same numbers.
SINGLE_THREAD_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
# A Ray instance started here listens on the loopback interface only and reports no usage statistics.
LOCAL_RAY_ENVIRONMENT = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}

BatchFunction = Callable[[list], list]


class JobFailed(RuntimeError):
    """A batch function raised in a worker; the message names the jobs and has the worker's traceback."""


@dataclass(frozen=True)
class _Chunk:
    """Consecutive jobs, starting at index ``first`` of the job list."""

    first: int
    jobs: list


@dataclass(frozen=True)
class _Outcome:
    """What a worker sends back for one chunk: the results, or the error text."""

    first: int
    results: list | None = None
    error: str | None = None


def _run_chunk(run_batch: BatchFunction, chunk: _Chunk) -> _Outcome:
    """One chunk in a worker: the batch function's results, or why it failed."""
    last = chunk.first + len(chunk.jobs) - 1
    where = f"{run_batch.__module__}.{run_batch.__qualname__} on jobs {chunk.first}..{last}"
    try:
        results = list(run_batch(chunk.jobs))
    except Exception:
        return _Outcome(chunk.first, error=f"{where} failed:\n{traceback.format_exc()}")
    if len(results) != len(chunk.jobs):
        return _Outcome(chunk.first, error=f"{where} returned {len(results)} results for {len(chunk.jobs)} jobs")
    return _Outcome(chunk.first, results)


def _run_chunk_pickled(run_batch: BatchFunction, chunk: _Chunk) -> bytes:
    """A Ray task: the outcome pickled, so results arrive as ordinary writable arrays, as from a pool."""
    return pickle.dumps(_run_chunk(run_batch, chunk))


def _importable(function: BatchFunction) -> BatchFunction:
    """The same function looked up under its module's import name when it lives in ``python -m``'s __main__."""
    spec = getattr(sys.modules.get(function.__module__), "__spec__", None)
    if function.__module__ != "__main__" or spec is None:
        return function
    return getattr(importlib.import_module(spec.name), function.__qualname__)


def balanced_chunks(jobs: Sequence, slots: int) -> list[_Chunk]:
    """Consecutive chunks of at most MAX_CHUNK_SIZE jobs, a whole number per worker slot where there are
    enough jobs, their sizes differing by one at most, so every slot gets about the same work."""
    count = max(1, min(len(jobs), max(math.ceil(len(jobs) / MAX_CHUNK_SIZE), max(slots, 1) * CHUNKS_PER_WORKER)))
    if count >= slots > 1:
        count = min(len(jobs), math.ceil(count / slots) * slots)
    small, extra = divmod(len(jobs), count)
    sizes = [small + (index < extra) for index in range(count)]
    firsts = [sum(sizes[:index]) for index in range(count)]
    return [_Chunk(first, list(jobs[first:first + size])) for first, size in zip(firsts, sizes)]


def make_chunks(jobs: Sequence, chunk_size: int) -> list[_Chunk]:
    """Consecutive chunks of ``chunk_size`` jobs (the last may be shorter)."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, got {chunk_size}")
    return [_Chunk(first, list(jobs[first:first + chunk_size])) for first in range(0, len(jobs), chunk_size)]


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables (those not set already) for the duration of the block."""
    added = {key: value for key, value in values.items() if key not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for key in added:
            os.environ.pop(key, None)


def _import_ray(local: bool) -> Any:
    """The ray module, or SystemExit with the install command when the extra is missing."""
    if local:
        for key, value in LOCAL_RAY_ENVIRONMENT.items():  # read by ray at import and by the processes it starts
            os.environ.setdefault(key, value)
    try:
        import ray
    except ImportError:
        raise SystemExit(RAY_MISSING) from None
    return ray


def _driver_source_path() -> str:
    """This process's import path without the interpreter's own directories, as a PYTHONPATH value."""
    interpreter = (sys.prefix, sys.base_prefix)
    return os.pathsep.join(entry for entry in sys.path if entry and not entry.startswith(interpreter))


@contextlib.contextmanager
def ray_connection(ray_address: str | None, workers: int | None = None) -> Iterator[None]:
    """Connect this process to Ray for the block ("local" starts an instance of ``workers`` CPUs).

    Does nothing without an address or when already connected; disconnects (and stops the local
    instance) only what it connected itself. The workers of a local instance import from this
    process's source directories; a cluster's workers import from the checkout where they run.
    """
    if ray_address is None:
        yield
        return
    local = ray_address == LOCAL_RAY
    ray = _import_ray(local)
    if ray.is_initialized():
        yield
        return
    if local:
        ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, logging_level="WARNING",
                 runtime_env={"env_vars": {"PYTHONPATH": _driver_source_path()}})
    else:
        ray.init(address=ray_address, logging_level="WARNING")
    try:
        yield
    finally:
        ray.shutdown()


@dataclass(frozen=True)
class _ChunkTask:
    """The pool's task: a picklable binding of the batch function."""

    run_batch: BatchFunction

    def __call__(self, chunk: _Chunk) -> _Outcome:
        """Run one chunk."""
        return _run_chunk(self.run_batch, chunk)


WORKER_DIED = ("a worker process died, and jobs {first}..{last} and every other chunk not yet returned were lost "
               "({error}); it was killed by a signal, most often the kernel's out-of-memory killer (see dmesg): "
               "run fewer --workers or free memory")


def _pool_outcomes(run_batch: BatchFunction, chunks: list[_Chunk], workers: int) -> Iterator[_Outcome]:
    """Chunk outcomes from a spawn process pool, as they complete.

    A worker that dies (SIGKILL, the out-of-memory killer) raises JobFailed naming a lost chunk: the
    executor sees the death, where a multiprocessing.Pool would replace the worker and wait forever for
    its lost chunk. On an early stop the chunks not started are cancelled; running ones finish.
    """
    task = _ChunkTask(run_batch)
    with _environment(SINGLE_THREAD_ENVIRONMENT):  # the workers start at the first submits, inside this block
        executor = concurrent.futures.ProcessPoolExecutor(min(workers, len(chunks)),
                                                          mp_context=multiprocessing.get_context("spawn"))
        futures = {executor.submit(task, chunk): chunk for chunk in chunks}
    try:
        for future in concurrent.futures.as_completed(futures):
            try:
                outcome = future.result()
            except concurrent.futures.process.BrokenProcessPool as error:
                chunk = futures[future]
                raise JobFailed(WORKER_DIED.format(first=chunk.first, last=chunk.first + len(chunk.jobs) - 1,
                                                   error=error)) from error
            yield outcome
    finally:
        executor.shutdown(wait=False, cancel_futures=True)


def _ray_outcomes(run_batch: BatchFunction, chunks: list[_Chunk]) -> Iterator[_Outcome]:
    """Chunk outcomes from Ray tasks of one CPU each, as they complete; unfinished tasks are cancelled."""
    import ray

    task = ray.remote(num_cpus=1)(_run_chunk_pickled)
    pending = [task.remote(run_batch, chunk) for chunk in chunks]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield pickle.loads(ray.get(done[0]))
    finally:
        for reference in pending:
            ray.cancel(reference, force=True)


def _slots(workers: int | None, ray_address: str | None) -> int:
    """Worker processes that run at once: the pool's size or the Ray cluster's CPUs."""
    if ray_address is None:
        return workers or os.cpu_count() or 1
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def run_jobs(run_batch: BatchFunction, jobs: Sequence, workers: int | None = None, ray_address: str | None = None,
             chunk_size: int | None = None, on_result: Callable[[int, Any], None] | None = None,
             progress: str | None = None) -> list:
    """Run ``run_batch`` on chunks of ``jobs`` in worker processes; return one result per job, in job order.

    ``run_batch(list_of_jobs) -> list_of_results`` must be a module-level function. ``workers`` is the
    pool size (default: every core) or, with ``ray_address="local"``, the local instance's CPUs.
    ``on_result(index, result)`` is called in this process as results arrive (in completion order).
    A failing job raises JobFailed naming the jobs, with the worker's traceback. With ``progress``
    (a description) a tqdm bar on stderr counts the finished jobs.
    """
    jobs = list(jobs)
    if not jobs:
        return []
    run_batch = _importable(run_batch)
    results: list = [None] * len(jobs)
    with ray_connection(ray_address, workers):
        slots = _slots(workers, ray_address)
        chunks = make_chunks(jobs, chunk_size) if chunk_size else balanced_chunks(jobs, slots)
        outcomes = (_pool_outcomes(run_batch, chunks, _slots(workers, None)) if ray_address is None
                    else _ray_outcomes(run_batch, chunks))
        bar = tqdm(total=len(jobs), desc=progress, unit="job", file=sys.stderr, disable=progress is None)
        with contextlib.closing(outcomes), bar:
            for outcome in outcomes:
                if outcome.error is not None:
                    raise JobFailed(outcome.error)
                for offset, result in enumerate(outcome.results):
                    results[outcome.first + offset] = result
                    if on_result is not None:
                        on_result(outcome.first + offset, result)
                bar.update(len(outcome.results))
    return results


def add_arguments(parser: argparse.ArgumentParser, chunk_size: bool = True) -> None:
    """The command-line options of a tool that fans out: --workers, --ray and (optionally) --chunk-size."""
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: all cores); with --ray local, the CPUs of that instance")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run on the Ray cluster at ADDRESS (HEAD:6379), or 'local' to start one here "
                             "(needs pip install -e '.[cluster]')")
    if chunk_size:
        parser.add_argument("--chunk-size", type=int, default=None,
                            help="jobs per worker task (default: about 4 equal tasks per worker, at most 16 jobs)")
