"""How the test run is spread over pytest-xdist workers (``make test`` runs ``pytest -n auto --dist loadgroup``).

Two rules, both about wall time and neither about what a test checks:

- A module whose module-scoped fixture is expensive (a C++ build, a recorded simulator run, a trained
  model) keeps all its tests on one worker, so the fixture is built once and not once per worker.
- The longest tests start first, so the run does not end with one worker finishing a 50 s test alone.
  The list comes from ``pytest --durations=40`` (tests over about 8 s on the 2-core machine).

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
LONG_MODULES = ("test_soak", "test_operator_watchdog", "test_bridge", "test_build_models", "test_adapter_kill",
                "test_tools_pipeline", "test_link_faults", "test_bench_lcm", "test_kick_tapes_and_dmdc_log",
                "test_offline", "test_cmpc_condensed", "test_bad_input", "test_batch")


def _module(item: pytest.Item) -> str:
    """The test module's name without the package path."""
    return item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else ""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the shared-fixture modules per module and move the long modules to the front."""
    for item in items:
        if _module(item) in SHARED_FIXTURE_MODULES:
            item.add_marker(pytest.mark.xdist_group(_module(item)))
    rank = {name: index for index, name in enumerate(LONG_MODULES)}
    items.sort(key=lambda item: rank.get(_module(item), len(rank)))  # stable: the rest keep their order
