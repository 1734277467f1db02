"""How the test run is spread over pytest-xdist workers (``make test`` runs ``pytest -n auto --dist loadgroup``).

Three rules, all about wall time and none about what a test checks:

- A module whose module-scoped fixture is expensive (a C++ build, a recorded simulator run, a trained
  model) keeps all its tests on one worker, so the fixture is built once and not once per worker.
- The real-time modules (``REALTIME_MODULES``) form one group. The watchdog's 60 s no-false-trip run
  (``tests/live_operator_run.py``) is started by the group's first test and runs in a thread while the
  group's other tests run; its test comes last in the group and checks it. The run is mostly waiting
  on the wall clock, so it costs that worker little.
- The longest work comes first (``LONGEST_FIRST``, from ``pytest --durations``, longest first, so the
  two workers finish together), and xdist keeps that order (it would otherwise sort groups by their
  number of tests).

Each worker's numerical libraries (torch, OpenBLAS) get one thread, as the robot and adapter
processes do (``common.stop_flag.limit_native_threads``): two workers with a thread per core each
fight over the two cores, and a 4 s MLP training test took 82 s beside another worker.
"""

from __future__ import annotations

from common.stop_flag import limit_native_threads

limit_native_threads()  # before numpy or torch is imported by any test module

import pytest  # noqa: E402  (after the thread limit, which must come before numpy)

SHARED_FIXTURE_MODULES = ("test_bridge", "test_bridge_events", "test_cmpc_condensed", "test_tools_pipeline",
                          "test_framework_policy", "test_parallel", "test_render", "test_model")
REALTIME_GROUP = "realtime"
REALTIME_MODULES = ("test_operator_watchdog", "test_adapter_kill", "test_link_faults")
LIVE_RUN_TEST = "test_a_live_operator_never_trips_the_watchdog_in_60_s_of_real_time"  # last of its group
LONGEST_FIRST = (REALTIME_GROUP, "test_soak", "test_bridge", "test_tools_pipeline", "test_bench_lcm",
                 "test_kick_tapes_and_dmdc_log", "test_offline", "test_build_models", "test_parallel", "test_batch",
                 "test_friction_sweep", "test_bench_adapter_lcm", "test_collect_paper_distribution",
                 "test_cmpc_condensed", "test_adapter_fast_tick", "test_bad_input", "test_closed_loop")
LIVE_RUN_WANTED = pytest.StashKey[bool]()


def _module(item: pytest.Item) -> str:
    """The test module's name without the package path."""
    return item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else ""


def _unit(item: pytest.Item) -> str:
    """The name of the work unit an item belongs to: its group, else its module."""
    return REALTIME_GROUP if _module(item) in REALTIME_MODULES else _module(item)


def _is_live_run_test(item: pytest.Item) -> bool:
    return _module(item) == "test_operator_watchdog" and item.name == LIVE_RUN_TEST


def pytest_configure(config: pytest.Config) -> None:
    """Keep the collection order below when xdist hands out the groups."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


@pytest.hookimpl(trylast=True)  # after -k / -m deselection: the items that run
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the shared-fixture and real-time modules; longest work first; the live-run test last in its group."""
    for item in items:
        if _module(item) in SHARED_FIXTURE_MODULES:
            item.add_marker(pytest.mark.xdist_group(_module(item)))
        elif _module(item) in REALTIME_MODULES:
            item.add_marker(pytest.mark.xdist_group(REALTIME_GROUP))
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: (rank.get(_unit(item), len(rank)), _is_live_run_test(item)))  # stable otherwise
    config.stash[LIVE_RUN_WANTED] = any(_is_live_run_test(item) for item in items)


@pytest.fixture(scope="session")
def live_operator_run():
    """The watchdog's 60 s live-operator run, started now in a thread (``tests/live_operator_run.py``)."""
    from live_operator_run import LiveOperatorRun

    run = LiveOperatorRun()
    yield run
    run.stop()


@pytest.fixture(autouse=True)
def _real_time_group_starts_the_live_run(request: pytest.FixtureRequest) -> None:
    """The first test of the real-time group starts the live-operator run, when its test is in this session."""
    if _module(request.node) in REALTIME_MODULES and request.config.stash.get(LIVE_RUN_WANTED, False):
        try:
            request.getfixturevalue("live_operator_run")
        except pytest.skip.Exception:
            pass  # no multicast here: the run's own test reports the skip
