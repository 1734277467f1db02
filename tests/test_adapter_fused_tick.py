"""The fused tick (one compiled call each for the MLP step, the learning and the MPC's solve) against the unfused one.

The unfused tick (``fused: false``: the same kernels one by one with the Python between them) is the oracle.
Held to the bit: tapes, du_ss, every status field but the measured solve time, and the robot's final state,
over closed-loop runs with the kicks (default ground, and friction 0.3 where the guard trips and daqp runs),
over the other pairings and references, and over observations with a bad value in them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adapter.policy import Observation, StatusFlag, make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.bench.adapter_qp_problems import _kick_schedule
from tests.framework_policy_support import with_states_kept
from tools.pipeline.closed_loop import constant_command, run_closed_loop

UNFUSED = {"fused": False}
RUN_S = 5.0  # three kicks (1.5, 3.0, 4.5 s), the guard engaged, both filters learning


class _Recorder:
    """A policy wrapper keeping each observation, tape, du_ss and status."""

    def __init__(self, policy):
        self.policy, self.observations, self.outputs = policy, [], []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation):
        output = self.policy.act(observation)
        self.observations.append(observation)
        self.outputs.append((output.tape.copy(), self.policy.offset.copy(), _status(output)))
        return output


def _status(output) -> tuple:
    """Every status field but the solve time (a clock reading), arrays as lists; and the tape's source."""
    fields = [(f.name, getattr(output.status, f.name)) for f in dataclasses.fields(output.status)
              if f.name != "solve_time_ms"]
    return tuple((name, value.tolist() if isinstance(value, np.ndarray) else value) for name, value in fields) + (
        int(output.source),)


def _run(config: dict, friction: float | None = None, run_s: float = RUN_S,
         policy: str = "mpc+finetune") -> tuple[_Recorder, np.ndarray]:
    """A 1 m/s run with the kicks; the recorder and the final qpos."""
    overrides = {"disturbances": {"impulses": _kick_schedule()}}
    if friction is not None:
        overrides["robot"] = {"ground_friction": friction}
    sim = build_simulation(load_scenario(overrides=overrides), seed=0)
    sim.reset()
    recorder = _Recorder(make_policy(policy, config))
    run_closed_loop(sim, recorder, constant_command([0.0, 1.0, 0.0]), run_s)
    return recorder, sim.plant.data.qpos.copy()


def _assert_same(outputs, expected) -> None:
    """Tapes, du_ss and statuses equal to the bit, tick by tick."""
    assert len(outputs) == len(expected)
    for tick, ((tape, offset, status), (tape_0, offset_0, status_0)) in enumerate(zip(outputs, expected)):
        assert np.array_equal(tape, tape_0), f"tick {tick}: tape"
        assert np.array_equal(offset, offset_0), f"tick {tick}: du_ss"
        assert status == status_0, f"tick {tick}: status {status} != {status_0}"


def test_the_default_tick_is_fused_on_every_step():
    policy = make_policy("mpc+finetune")
    assert policy.config.fused and policy.mlp_step.kernel is not None and policy.learning_kernel is not None
    assert policy.mpc._step_kernel is not None
    old = make_policy("mpc+finetune", UNFUSED)
    assert old.mlp_step.kernel is None and old.learning_kernel is None and old.mpc._step_kernel is None


@pytest.mark.parametrize("friction", [None, 0.3], ids=["default ground", "friction 0.3"])
def test_fused_tick_equals_the_unfused_tick_in_closed_loop(friction):
    fused, qpos = _run({}, friction)
    unfused, qpos_0 = _run(UNFUSED, friction)
    _assert_same(fused.outputs, unfused.outputs)
    np.testing.assert_array_equal(qpos, qpos_0)
    tapes, offsets = np.array([o[0] for o in fused.outputs]), np.array([o[1] for o in fused.outputs])
    assert np.abs(tapes).max() > 0.1 and np.abs(offsets).max() > 1e-3  # the tape and du_ss act
    qp = fused.policy.mpc._qp
    assert qp.certified > 100
    if friction is not None:
        assert qp.fallbacks > 0  # daqp answered some ticks


@pytest.mark.parametrize("config", [
    {"mlp_filter": {"regressor": "executed", "measurement_noise": 1e5}},
    {"mlp_filter": {"regressor": "operator", "measurement_noise": 1e5}},
    {"reference": "learned"},
    {"reference_jacobian": "analytic"},
    {"mpc": {"fix_first_step": True}},
], ids=["executed pairing", "operator pairing", "learned reference", "analytic jacobian", "fixed first step"])
def test_fused_tick_equals_the_unfused_tick_with_other_options(config):
    fused, _ = _run(config, run_s=3.5)
    unfused, _ = _run({**config, **UNFUSED}, run_s=3.5)
    _assert_same(fused.outputs, unfused.outputs)


def test_the_estimate_only_policy_learning_the_mlp_runs_unfused_and_equals_itself():
    """`mlp` with MLP finetuning has no DMDc part: the fused steps stay off together, and it runs as before."""
    fused, _ = _run({"mlp_finetune": True}, run_s=3.0, policy="mlp")
    unfused, _ = _run({"mlp_finetune": True, **UNFUSED}, run_s=3.0, policy="mlp")
    assert fused.policy.mlp_step.kernel is None and fused.policy.mlp.filter.num_updates > 0
    _assert_same(fused.outputs, unfused.outputs)


def _corrupted(observation: Observation, field: str, value: float) -> Observation:
    """``observation`` with one value replaced: a field's first entry, or the history's newest executed command."""
    if field == "command_total":
        history = dataclasses.replace(observation.history, command_total=observation.history.command_total.copy())
        history.command_total[-1, 1] = value
        return dataclasses.replace(observation, history=history)
    if field == "operator_history":
        history = dataclasses.replace(observation.history,
                                      command_operator=observation.history.command_operator.copy())
        history.command_operator[-6, 0] = value  # a row the MLP samples (every 10 ms)
        return dataclasses.replace(observation, history=history)
    array = getattr(observation, field).copy()
    array[0] = value
    return dataclasses.replace(observation, **{field: array})


def _replay(observations: list[Observation], configs: dict[str, dict]) -> dict[str, list]:
    """Each config's mpc+finetune outputs over the same observations, by name."""
    outputs = {}
    for name, config in configs.items():
        recorder = _Recorder(make_policy("mpc+finetune", config))
        recorder.reset()
        for observation in observations:
            recorder.act(observation)
        outputs[name] = recorder.outputs
    return outputs


@pytest.fixture(scope="module")
def recorded():
    """Observations of a fused closed-loop run to replay."""
    return _run({}, run_s=3.0)[0].observations


@pytest.mark.parametrize("field, value, flag", [
    ("velocity", np.nan, StatusFlag.NAN_SEEN),  # a non-finite input
    ("operator_history", np.inf, StatusFlag.NAN_SEEN),
    ("velocity", 10.0, StatusFlag.LEARNING_FROZEN),  # an error beyond max_error
    ("command_total", np.nan, StatusFlag.SOLVER_FAILED),  # a non-finite playing offset: the MPC's invalid state
])
def test_fused_tick_equals_the_unfused_tick_on_bad_input(recorded, field, value, flag):
    bad_at = {100, 101, 130}
    observations = [_corrupted(o, field, value) if tick in bad_at else o for tick, o in enumerate(recorded)]
    outputs = _replay(observations, {"fused": {}, "unfused": UNFUSED})
    _assert_same(outputs["fused"], outputs["unfused"])
    flags = dict(outputs["fused"][100][2][:-1])["flags"]
    assert flags & flag


def _with_lost_states(observation: Observation, rng: np.random.Generator, share: float) -> Observation:
    """``observation`` with ``share`` of its history states lost on the link (never the newest)."""
    keep = rng.random(len(observation.history)) >= share
    keep[-1] = True
    return with_states_kept(observation, keep)


def test_fused_tick_equals_the_unfused_and_numpy_ticks_with_5_percent_of_the_states_lost(recorded):
    """Each lost window state is stood in for by its neighbour on every path alike, and the framework keeps
    adapting (before, any lost window state held the tape at zero for that tick and restarted the embedding)."""
    rng = np.random.default_rng(3)
    observations = [_with_lost_states(o, rng, 0.05) for o in recorded]
    outputs = _replay(observations, {"fused": {}, "unfused": UNFUSED, "numpy": {"compiled": False}})
    _assert_same(outputs["fused"], outputs["unfused"])
    modes = [dict(status[:-1])["mode"] for _, _, status in outputs["fused"]]
    assert sum(mode == modes[-1] for mode in modes[-50:]) == 50 and modes[-1].name == "ADAPTING"
    for (tape, _, _), (tape_0, _, _) in zip(outputs["fused"], outputs["numpy"]):
        np.testing.assert_allclose(tape, tape_0, rtol=0, atol=1e-6)
