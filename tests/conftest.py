"""How the test run is spread over pytest-xdist workers (``make test`` runs ``pytest -n auto --dist loadgroup``).

Three rules, all about wall time and none about what a test checks:

- A module whose module-scoped fixture is expensive (a C++ build, a recorded simulator run, a trained
  model) keeps all its tests on one worker, so the fixture is built once and not once per worker.
- Two long real-time runs (``tests/realtime_runs.py``: the watchdog's 60 s no-false-trip run and 30 s of
  adapter kills) go on in threads beside the other tests of one group (``BESIDE_RUNS_MODULES``): its
  first test starts them, their tests come last in the group and check them. The runs are mostly
  waiting on the wall clock, so they cost that worker little. The tests beside them are lockstep or
  offline runs whose results do not depend on the host's load, and the short kill tests; the
  load-sensitive link-fault tests (a 40 ms delay seen as tape steps) stay out of it.
- The longest work comes first (``LONGEST_FIRST``, from ``pytest --durations``, longest first, so the
  two workers finish together), and xdist keeps that order (it would otherwise sort groups by their
  number of tests).

Before any worker starts, the session compiles or loads numba's on-disk caches once
(``tools/operate/warm_caches.py``; a few seconds when they are warm). On a fresh clone, or after a
kernel's source changed, the first adapter otherwise compiles for minutes inside whichever test
started it, past that test's start-up waits.

Each worker's numerical libraries (torch, OpenBLAS) get one thread, as the robot and adapter
processes do (``common.stop_flag.limit_native_threads``): two workers with a thread per core each
fight over the two cores, and a 4 s MLP training test took 82 s beside another worker.
"""

from __future__ import annotations

import os
import sys

from common.stop_flag import limit_native_threads

limit_native_threads()  # before numpy or torch is imported by any test module

import pytest  # noqa: E402  (after the thread limit, which must come before numpy)

SHARED_FIXTURE_MODULES = ("test_bridge", "test_cmpc_condensed", "test_tools_pipeline", "test_framework_policy",
                          "test_framework_learning", "test_parallel", "test_render", "test_model", "test_adapter_qp_solvers",
                          "test_adapter_fast_tick", "test_harm_guard_recorded", "test_provenance")
BESIDE_RUNS_GROUP = "beside_background_runs"
BESIDE_RUNS_MODULES = ("test_operator_watchdog", "test_adapter_kill", "test_offline", "test_kick_tapes_and_dmdc_log")
BACKGROUND_RUNS = {  # fixture (tests/realtime_runs.py) -> (module, test) that checks it, last in its group
    "live_operator_run": ("test_operator_watchdog",
                          "test_a_live_operator_never_trips_the_watchdog_in_60_s_of_real_time"),
    "repeated_kill_run": ("test_adapter_kill", "test_adapter_killed_every_3_s_for_30_s_never_makes_the_robot_fall"),
}
LONGEST_FIRST = ("test_soak", BESIDE_RUNS_GROUP, "test_tools_pipeline", "test_build_models", "test_link_faults",
                 "test_bridge", "test_parallel", "test_bench_lcm", "test_bench_adapter_lcm", "test_batch",
                 "test_friction_sweep", "test_cmpc_condensed", "test_adapter_fast_tick", "test_bad_input",
                 "test_closed_loop", "test_collect_paper_distribution", "test_adapter_qp_solvers",
                 "test_log_to_steady_state", "test_impulse_wire", "test_launch")
RUNS_WANTED = pytest.StashKey[set]()


def _module(item: pytest.Item) -> str:
    """The test module's name without the package path."""
    return item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else ""


def _unit(item: pytest.Item) -> str:
    """The name of the work unit an item belongs to: its group, else its module."""
    return BESIDE_RUNS_GROUP if _module(item) in BESIDE_RUNS_MODULES else _module(item)


def _checked_run(item: pytest.Item) -> str | None:
    """The background run this item checks, or None."""
    return next((name for name, test in BACKGROUND_RUNS.items() if test == (_module(item), item.name)), None)


@pytest.hookimpl(tryfirst=True)  # before xdist starts its workers
def pytest_sessionstart(session: pytest.Session) -> None:
    """Warm numba's caches once, in the controller (or the only process without xdist)."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    from tools.operate.warm_caches import WarmError, warm

    try:
        elapsed = warm()
    except WarmError as error:  # the tests that use the kernels report what is wrong
        print(f"conftest: {error}", file=sys.stderr)
        return
    if elapsed > 30.0:
        print(f"conftest: numba's caches compiled in {elapsed:.0f} s before the tests", file=sys.stderr)


def pytest_configure(config: pytest.Config) -> None:
    """Keep the collection order below when xdist hands out the groups."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


@pytest.hookimpl(trylast=True)  # after -k / -m deselection: the items that run
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the shared-fixture modules and those beside the background runs; longest work first; the background
    runs' tests last in their group."""
    for item in items:
        if _module(item) in SHARED_FIXTURE_MODULES:
            item.add_marker(pytest.mark.xdist_group(_module(item)))
        elif _module(item) in BESIDE_RUNS_MODULES:
            item.add_marker(pytest.mark.xdist_group(BESIDE_RUNS_GROUP))
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: (rank.get(_unit(item), len(rank)), _checked_run(item) is not None))  # stable
    config.stash[RUNS_WANTED] = {_checked_run(item) for item in items} - {None}


def _background_run(name: str):
    """A session fixture's body: the run started now in a thread, stopped at the session's end if still going."""
    import realtime_runs

    run = realtime_runs.start(name)
    yield run
    run.stop()


@pytest.fixture(scope="session")
def live_operator_run():
    """The watchdog's 60 s live-operator run (``tests/realtime_runs.py``)."""
    yield from _background_run("live_operator_run")


@pytest.fixture(scope="session")
def repeated_kill_run():
    """30 s of a real-time robot whose adapter is killed every 3 s (``tests/realtime_runs.py``)."""
    yield from _background_run("repeated_kill_run")


@pytest.fixture(autouse=True)
def _the_group_starts_the_background_runs(request: pytest.FixtureRequest) -> None:
    """The first test of the group beside the background runs starts those whose tests are in this session."""
    if _module(request.node) not in BESIDE_RUNS_MODULES:
        return
    for name in sorted(request.config.stash.get(RUNS_WANTED, set())):
        try:
            request.getfixturevalue(name)
        except pytest.skip.Exception:
            pass  # no multicast here: the run's own test reports the skip
