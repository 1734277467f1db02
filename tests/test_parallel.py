"""The chunked executor (tools.pipeline.parallel): order, chunking, errors, missing Ray; and Ray against the process pool."""

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

from parallel_support import BAD_JOB, dying_batch, failing_batch, short_batch, square_batch
from tools.pipeline import parallel, steady_state_episodes, walk_check

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
JOBS = list(range(10))


def test_chunks_are_consecutive_and_cover_every_job():
    chunks = parallel.make_chunks(JOBS, 4)
    assert [(chunk.first, chunk.jobs) for chunk in chunks] == [(0, [0, 1, 2, 3]), (4, [4, 5, 6, 7]), (8, [8, 9])]
    with pytest.raises(ValueError, match="chunk_size"):
        parallel.make_chunks(JOBS, 0)


def _sizes(n_jobs: int, slots: int) -> list[int]:
    chunks = parallel.balanced_chunks(list(range(n_jobs)), slots)
    assert [job for chunk in chunks for job in chunk.jobs] == list(range(n_jobs))  # consecutive, every job once
    assert [chunk.first for chunk in chunks] == [chunk.jobs[0] for chunk in chunks]
    return [len(chunk.jobs) for chunk in chunks]


def test_default_chunks_are_about_equal_and_a_whole_number_per_slot():
    assert _sizes(50, 2) == [7, 7] + [6] * 6  # each of the 2 slots gets 25 jobs, not 28 and 22
    assert _sizes(3, 2) == [1, 1, 1] and _sizes(80, 2) == [10] * 8
    sizes = _sizes(12_000, 64)
    assert max(sizes) == parallel.MAX_CHUNK_SIZE and len(sizes) % 64 == 0 and max(sizes) - min(sizes) <= 1
    assert _sizes(1, 4) == [1]


def test_process_pool_returns_results_in_job_order_and_runs_a_chunk_in_one_process():
    seen = {}
    results = parallel.run_jobs(square_batch, JOBS, workers=2, chunk_size=5, on_result=seen.__setitem__)
    assert [square for square, _ in results] == [job * job for job in JOBS]
    assert sorted(seen) == JOBS and seen[7] == results[7]
    pids = [pid for _, pid in results]
    assert len(set(pids[:5])) == 1 and len(set(pids[5:])) == 1 and os.getpid() not in pids


def test_a_failing_job_raises_job_failed_naming_the_jobs_and_the_error():
    with pytest.raises(parallel.JobFailed) as failure:
        parallel.run_jobs(failing_batch, JOBS, workers=2, chunk_size=2)
    message = str(failure.value)
    assert f"failing_batch on jobs {BAD_JOB - 1}..{BAD_JOB}" in message
    assert f"ValueError: job {BAD_JOB} is bad" in message
    with pytest.raises(parallel.JobFailed, match="returned 1 results for 2 jobs"):
        parallel.run_jobs(short_batch, [1, 2], workers=1, chunk_size=2)


def test_a_worker_killed_mid_run_raises_job_failed_instead_of_waiting_forever():
    # a multiprocessing.Pool replaced a killed worker and waited for its lost chunk without end
    with pytest.raises(parallel.JobFailed, match="worker process died, and jobs .* were lost .*out-of-memory killer"):
        parallel.run_jobs(dying_batch, JOBS, workers=2, chunk_size=2)


def test_ray_missing_gives_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(SystemExit) as failure:
        parallel.run_jobs(square_batch, JOBS, ray_address="local")
    assert str(failure.value) == parallel.RAY_MISSING and "pip install -e '.[cluster]'" in parallel.RAY_MISSING


def test_importing_the_tools_does_not_import_ray():
    code = ("import sys, tools.pipeline.collect_steady_state, tools.pipeline.walk_check, tools.pipeline.fit_dmdc, tools.paper.experiments; "
            "print('ray' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                            env=dict(os.environ, PYTHONPATH=ROOT))
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "False"


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance (loopback only, 2 CPUs) for the tests below; stopped afterwards."""
    if importlib.util.find_spec("ray") is None:  # not imported here: tools.pipeline.parallel sets its environment first
        pytest.skip("ray is not installed (pip install -e '.[cluster]')")
    with parallel.ray_connection(parallel.LOCAL_RAY, workers=2):
        yield parallel.LOCAL_RAY


def test_ray_returns_results_in_job_order_and_reports_failures(local_ray):
    results = parallel.run_jobs(square_batch, JOBS, ray_address=local_ray, chunk_size=3)
    assert [square for square, _ in results] == [job * job for job in JOBS]
    with pytest.raises(parallel.JobFailed, match=f"ValueError: job {BAD_JOB} is bad"):
        parallel.run_jobs(failing_batch, JOBS, ray_address=local_ray, chunk_size=3)


def test_collection_on_ray_is_identical_to_the_process_pool(local_ray):
    pool = steady_state_episodes.collect(3, seed=5, workers=2, duration_s=1.0, quiet=True)
    ray = steady_state_episodes.collect(3, seed=5, workers=2, duration_s=1.0, quiet=True, ray_address=local_ray,
                                       chunk_size=2)
    assert pool["falls"] == ray["falls"] and pool["arrays"].keys() == ray["arrays"].keys()
    assert pool["arrays"]["velocity"].shape == (3, 100, 3)
    for key, value in pool["arrays"].items():
        assert np.array_equal(value, ray["arrays"][key]), key


def test_walk_check_on_ray_matches_the_process_pool(local_ray):
    def without_wall_time(summary):
        return {key: value for key, value in summary.items() if key != "wall_s"}

    pool = walk_check.run(2, seed=3, duration_s=3.0, workers=2, quiet=True)
    ray = walk_check.run(2, seed=3, duration_s=3.0, quiet=True, ray_address=local_ray)
    assert without_wall_time(pool) == without_wall_time(ray) and pool["vx_mae"] is not None
