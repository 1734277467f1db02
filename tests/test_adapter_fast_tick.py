"""The fast adapter tick (compiled kernels, daqp) against the old one (numpy, OSQP) over in-process closed-loop runs."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.bench.adapter_qp_problems import _kick_schedule
from tools.pipeline.closed_loop import constant_command, run_closed_loop

RUN_S = 5.0  # three kicks (1.5, 3.0, 4.5 s), the guard engaged, both filters learning
OLD = {"compiled": False, "mpc": {"solver": "osqp"}}
OLD_TIGHT = {"compiled": False, "mpc": {"solver": "osqp", "absolute_tolerance": 1e-10, "relative_tolerance": 1e-10,
                                        "max_iterations": 100000}}
ROUNDING = 1e-12  # compiled against numpy on the same solver: only summation order differs
OSQP_SLACK = 1e-5  # daqp against OSQP at its 1e-6 tolerance: OSQP's own error where its refinement fails
TIGHT = 1e-8  # daqp against OSQP at 1e-10


class _Tapes:
    """A policy wrapper keeping every tape and du_ss."""

    def __init__(self, policy):
        self.policy, self.tapes, self.offsets, self.pending = policy, [], [], []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        self.pending.append(self.policy.kernels_pending)  # before the tick: it may take the kernels over
        output = self.policy.act(observation)
        self.tapes.append(output.tape.copy())
        self.offsets.append(self.policy.offset.copy())
        return output


def _run(config: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tapes, du_ss and final qpos of a 1 m/s run with the kicks."""
    sim = build_simulation(load_scenario(overrides={"disturbances": {"impulses": _kick_schedule()}}), seed=0)
    sim.reset()
    recorder = _Tapes(make_policy("mpc+finetune", config))
    _, fell = run_closed_loop(sim, recorder, constant_command([0.0, 1.0, 0.0]), RUN_S)
    assert not fell
    return np.array(recorder.tapes), np.array(recorder.offsets), sim.plant.data.qpos.copy()


@pytest.fixture(scope="module")
def old_run():
    return _run(OLD)


def test_the_default_tick_is_the_new_one():
    policy = make_policy("mpc+finetune")
    assert policy.config.compiled and policy.config.mpc.solver == "warm_daqp"
    assert policy.mpc._kernel is not None and policy.mlp._kernel is not None


def test_compiled_tick_equals_the_numpy_tick_to_rounding(old_run):
    tapes, offsets, qpos = _run({"mpc": {"solver": "osqp"}})
    assert np.max(np.abs(old_run[0])) > 0.1 and np.max(np.abs(old_run[1])) > 1e-3  # tapes and du_ss did act
    np.testing.assert_allclose(tapes, old_run[0], rtol=0, atol=ROUNDING * 100)
    np.testing.assert_allclose(offsets, old_run[1], rtol=0, atol=ROUNDING * 100)
    np.testing.assert_allclose(qpos, old_run[2], rtol=0, atol=1e-9)


def test_new_tick_equals_the_old_tick(old_run):
    tapes, offsets, qpos = _run({})
    np.testing.assert_allclose(tapes, old_run[0], rtol=0, atol=OSQP_SLACK)
    np.testing.assert_allclose(offsets, old_run[1], rtol=0, atol=OSQP_SLACK)
    np.testing.assert_allclose(qpos, old_run[2], rtol=0, atol=1e-6)


def test_new_tick_equals_the_old_tick_on_a_tight_oracle():
    new, tight = _run({}), _run(OLD_TIGHT)
    np.testing.assert_allclose(new[0], tight[0], rtol=0, atol=TIGHT)
    np.testing.assert_allclose(new[1], tight[1], rtol=0, atol=TIGHT)


BACKGROUND_RUN = """
import json, sys
import numpy as np
from adapter import kernels
kernels.load_in_background()
from tests.test_adapter_fast_tick import _run_policy
from adapter.policy import make_policy
tapes, pending = _run_policy(make_policy("mpc+finetune"))
print(json.dumps({"numpy_ticks": int(sum(pending)), "ticks": len(pending), "tapes": tapes.tolist()}))
"""


def _run_policy(policy) -> tuple[np.ndarray, list[bool]]:
    """Tapes of a 1 m/s run with the kicks, for ``policy`` as built, and whether each tick still waited for kernels."""
    sim = build_simulation(load_scenario(overrides={"disturbances": {"impulses": _kick_schedule()}}), seed=0)
    sim.reset()
    recorder = _Tapes(policy)
    run_closed_loop(sim, recorder, constant_command([0.0, 1.0, 0.0]), RUN_S)
    return np.array(recorder.tapes), recorder.pending


def test_kernels_loaded_in_the_background_take_over_mid_run_with_the_same_tapes():
    import json
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", BACKGROUND_RUN], capture_output=True, text=True, timeout=300,
                         cwd=root, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"{result['numpy_ticks']} of {result['ticks']} ticks on the numpy path before the kernels took over")
    assert 0 < result["numpy_ticks"] < result["ticks"]  # the switch happened during the run
    at_once, pending = _run_policy(make_policy("mpc+finetune"))
    assert not any(pending)
    np.testing.assert_allclose(np.array(result["tapes"]), at_once, rtol=0, atol=1e-9)
