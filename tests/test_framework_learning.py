"""The framework policy's learning: which command history the MLP update pairs v with, when it waits, and
the reference the MPC regulates to once the MLP has learnt (synthetic models)."""

import dataclasses

import numpy as np
import pytest
import torch

from adapter.mlp_finetune import FinetuneConfig, FinetunedSteadyStateEstimator, SteadyCommandGate
from adapter.policy import Observation, OperatorSwitches, StateHistory
from adapter.steady_state_mlp import MlpConfig, SteadyStateMlp, save_mlp
from tests.framework_policy_support import HISTORY, write_models
from tests.framework_policy_support import framework_policy as _policy
from tests.framework_policy_support import observation as _observation


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Synthetic models on disk for this module's policies."""
    return write_models(tmp_path_factory.mktemp("models"))

def _observation_executing(t: float, velocity, offset, command=(0.0, 1.0, 0.0)) -> Observation:
    """An observation whose robot executes ``command + offset`` (a tape playing) for the whole history."""
    command, executed = np.asarray(command, float), np.asarray(command, float) + np.asarray(offset, float)
    times = t - np.arange(HISTORY)[::-1] * 0.002
    phases = (times[:, None] / 0.26 + np.array([0.25, 0.75, 0.75, 0.25])) % 1.0
    history = StateHistory(times, np.tile(command, (HISTORY, 1)), np.tile(executed, (HISTORY, 1)), phases,
                           np.tile(velocity, (HISTORY, 1)))
    return Observation(t, int(t * 500), command, executed, phases[-1], np.asarray(velocity, float), np.zeros(3),
                       OperatorSwitches(), True, history)


@pytest.mark.parametrize("regressor", ["executed", "operator", "compensated"])
def test_mlp_update_pairs_v_with_the_configured_command_history(models, regressor):
    filter_config = FinetuneConfig(regressor=regressor, settle_s=0.0)
    policy = _policy(models, use_mpc=False, mlp_finetune=True, mlp_filter=filter_config)
    reference = FinetunedSteadyStateEstimator(policy.mlp.network, filter_config)
    velocity, offset = np.array([0.0, 0.8, 0.1]), np.array([0.0, 0.3, 0.0])
    for k in range(5):
        observation = _observation_executing(1.0 + 0.02 * k, velocity, offset)
        policy.act(observation)
        rows = slice(-1 - 5 * policy.history_steps, None, 5)  # the MLP's 100 Hz samples of the 500 Hz history
        contacts = observation.history.contact_phase[rows]
        operator = reference.estimate_for(observation.history.command_operator[rows], contacts)
        executed = reference.estimate_for(observation.history.command_total[rows], contacts)
        paired = {"executed": executed, "operator": operator,  # compensated: u's features, the tape's effect removed
                  "compensated": dataclasses.replace(operator, pretrained_velocity=executed.pretrained_velocity)}
        reference.update(paired[regressor], velocity)
    assert np.allclose(policy.mlp.filter.weights, reference.filter.weights, atol=1e-12)


def test_mlp_updates_wait_until_the_operator_command_has_settled(models):
    policy = _policy(models, use_mpc=False, mlp_finetune=True, mlp_filter=FinetuneConfig(settle_s=0.5))
    times = 1.0 + 0.02 * np.arange(40)  # 0.8 s at 50 Hz
    for t in times:
        policy.act(_observation(t, [0.0, 0.9, 0.0]))
    assert policy.mlp.filter.num_updates == np.sum(times - times[0] >= 0.5 - 1e-9)


def test_steady_command_gate_restarts_on_a_command_change():
    gate = SteadyCommandGate(settle_s=1.0)
    assert not gate.steady(0.0, np.array([0.0, 1.0, 0.0]))
    assert gate.steady(1.0, np.array([0.0, 1.005, 0.0]))  # within the tolerance: the same command
    assert not gate.steady(1.2, np.array([0.0, 0.5, 0.0]))
    assert not gate.steady(2.1, np.array([0.0, 0.5, 0.0]))
    assert gate.steady(2.2, np.array([0.0, 0.5, 0.0]))


def test_finetune_config_rejects_an_unknown_regressor_and_a_negative_settling_time():
    with pytest.raises(ValueError, match="regressor 'measured'"):
        FinetuneConfig(regressor="measured")
    with pytest.raises(ValueError, match="settle_s"):
        FinetuneConfig(settle_s=-1.0)


SLOW_DOWN = np.array([0.0, 0.04, 0.0])  # m/s: a steady load's effect on the steady state, learnt by the MLP
FROZEN_PHASES = np.array([0.25, 0.75, 0.75, 0.25])  # FR, FL, HR, HL held: one trot instant
FIT_STEPS = 200  # full-batch Adam steps: enough for an MLP whose v_ss_hat follows the command near (0, 1, 0)


@pytest.fixture(scope="module")
def command_following_models(models, tmp_path_factory):
    """The DMDc model of ``models`` with an MLP fitted to v_ss = u (a robot that reaches its command)."""
    folder = tmp_path_factory.mktemp("following")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a tiny fit: threads only contend on a shared machine
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    network = SteadyStateMlp(MlpConfig())
    steps = network.config.history_steps + 1
    commands = np.array([0.0, 1.0, 0.0]) + rng.uniform(-0.6, 0.6, size=(256, 3))
    observations = np.hstack([np.tile(commands, steps), rng.uniform(size=(256, 4 * steps))])
    network.set_normalisation(observations, commands)
    inputs, targets = torch.tensor(observations, dtype=torch.float32), torch.tensor(commands, dtype=torch.float32)
    optimiser = torch.optim.Adam(network.parameters(), lr=1e-2)
    for _ in range(FIT_STEPS):
        optimiser.zero_grad()
        loss = torch.mean((network.forward_standardised(inputs) - network.standardise_targets(targets)) ** 2)
        loss.backward()
        optimiser.step()
    torch.set_num_threads(threads)
    save_mlp(folder / "mlp.npz", network)
    (folder / "dmdc.npz").write_bytes((models / "dmdc.npz").read_bytes())
    return folder


def _frozen_gait_observation(t: float, velocity) -> Observation:
    """An observation whose MLP input does not change with t (contact phases held), so v_ss_hat is constant."""
    observation = _observation(t, velocity)
    phases = np.tile(FROZEN_PHASES, (HISTORY, 1))
    history = dataclasses.replace(observation.history, contact_phase=phases)
    return dataclasses.replace(observation, contact_phase=FROZEN_PHASES, history=history)


def _after_learning_a_slow_down(models, reference: str):
    """A finetuning policy fed a robot that runs SLOW_DOWN below the pretrained estimate; its last output."""
    policy = _policy(models, mlp_finetune=True, reference=reference,
                     mlp_filter=FinetuneConfig(measurement_noise=1e-3, settle_s=0.0))
    pretrained = policy.steady_state_estimates(_frozen_gait_observation(1.0, np.zeros(3))).operator
    for k in range(60):
        output = policy.act(_frozen_gait_observation(1.0 + 0.02 * k, pretrained - SLOW_DOWN))
    return policy, output, pretrained


def test_nominal_reference_regulates_back_to_the_pretrained_steady_state(command_following_models):
    """Old behaviour (reference: learned): the learnt slow-down becomes the reference and the MPC stops correcting."""
    learned_policy, learned, pretrained = _after_learning_a_slow_down(command_following_models, "learned")
    assert np.allclose(learned.status.error, 0.0, atol=5e-3)  # the learnt steady state is where the robot is
    policy, output, _ = _after_learning_a_slow_down(command_following_models, "nominal")
    assert output.status.error[1] == pytest.approx(SLOW_DOWN[1], abs=5e-3)  # e = v_ss_pretrained(u) - v
    estimates = policy.steady_state_estimates(_frozen_gait_observation(2.2, pretrained))
    assert np.allclose(estimates.reference, pretrained, atol=2e-3)  # v_ss_learned(u + du_ss) = v_ss_pretrained(u)
    assert np.any(np.abs(estimates.offset) > 1e-3)
    assert output.tape[:, 1].mean() > np.abs(learned.tape[:, 1]).mean() + 0.01  # the MPC pushes back up


def test_nominal_reference_changes_nothing_before_the_mlp_has_learnt(models):
    nominal, learned = _policy(models), _policy(models, reference="learned")
    for k in range(12):
        observation = _observation(1.0 + 0.02 * k, [0.0, 0.5, 0.0])
        a, b = nominal.act(observation), learned.act(observation)
        assert np.array_equal(a.tape, b.tape) and np.array_equal(a.status.error, b.status.error)
    assert not nominal.offset.any()


def test_unknown_reference_is_refused_with_the_choices(models):
    with pytest.raises(ValueError, match="nominal"):
        _policy(models, reference="pretrained")
