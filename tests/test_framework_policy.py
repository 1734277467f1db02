"""The adaptation framework as an adapter policy: switches, safety, model files (synthetic models)."""

import dataclasses

import numpy as np
import pytest
import torch

from adapter.artifact_io import ArtifactFileError
from adapter.dmdc import DmdcModel, save_dmdc
from adapter.framework_config import FrameworkConfig
from adapter.framework_policy import FrameworkPolicy
from adapter.harm_guard import HarmGuardConfig
from adapter.mlp_finetune import FinetuneConfig, FinetunedSteadyStateEstimator, SteadyCommandGate
from adapter.policy import AdapterMode, Observation, OperatorSwitches, StateHistory, StatusFlag, make_policy
from adapter.steady_state_mlp import MlpConfig, SteadyStateMlp, save_mlp

HISTORY = 100  # states at 500 Hz
NO_GUARD = HarmGuardConfig(enabled=False)  # tests of the MPC and learning mechanics


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A small trained-looking MLP and a stable DMDc model on disk."""
    folder = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    network = SteadyStateMlp(MlpConfig())
    rng = np.random.default_rng(0)
    network.set_normalisation(rng.normal(size=(200, 77)), rng.normal(size=(200, 3)))
    save_mlp(folder / "mlp.npz", network)
    n, m = 30, 3
    a = np.zeros((n, n)); a[:3, :3] = 0.9 * np.eye(3); a[3:, :-3] = np.eye(n - 3)
    b = np.zeros((n, m)); b[:3] = -0.3 * np.eye(3)
    save_dmdc(folder / "dmdc.npz", DmdcModel(a, b, np.eye(n + m)))
    return folder


def _observation(t: float, velocity, switches=OperatorSwitches(), ok=True) -> Observation:
    command = np.array([0.0, 1.0, 0.0])
    times = t - np.arange(HISTORY)[::-1] * 0.002
    phases = (times[:, None] / 0.26 + np.array([0.25, 0.75, 0.75, 0.25])) % 1.0
    history = StateHistory(times, np.tile(command, (HISTORY, 1)), np.tile(command, (HISTORY, 1)), phases,
                           np.tile(velocity, (HISTORY, 1)))
    return Observation(t, int(t * 500), command, command, phases[-1], np.asarray(velocity, float), np.zeros(3),
                       switches, ok, history)


def _policy(models, **options) -> FrameworkPolicy:
    options.setdefault("harm_guard", NO_GUARD)
    return FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), dmdc_model=str(models / "dmdc.npz"),
                                           **options))


def test_registry_builds_the_three_framework_policies(models):
    paths = {"mlp_model": str(models / "mlp.npz"), "dmdc_model": str(models / "dmdc.npz")}
    assert make_policy("mlp", paths).config.use_mpc is False
    assert make_policy("mpc", paths).config.dmdc_finetune is False
    both = make_policy("mpc+finetune", paths).config
    assert both.mlp_finetune and both.dmdc_finetune and both.use_mpc


def test_mpc_policy_sends_a_tape_against_the_error(models):
    policy = _policy(models)
    for k in range(12):
        output = policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.5, 0.0]))
    assert output.status.mode == AdapterMode.ADAPTING
    assert output.tape.shape == (10, 3)
    assert np.all(np.abs(output.tape) <= 0.5 + 1e-9)
    assert np.any(output.tape != 0.0)


def test_estimate_only_policy_sends_zero_tapes(models):
    policy = FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), use_mpc=False))
    output = policy.act(_observation(1.0, [0.0, 0.5, 0.0]))
    assert np.all(output.tape == 0.0) and output.status.mode == AdapterMode.ESTIMATING
    assert np.any(output.status.velocity_steady_state != 0.0)


def test_nan_state_zeroes_the_tape_and_freezes_learning(models):
    policy = _policy(models, mlp_finetune=True, dmdc_finetune=True)
    for k in range(12):
        policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.9, 0.0]))
    bad = policy.act(_observation(1.3, [0.0, np.nan, 0.0]))
    assert np.all(bad.tape == 0.0)
    assert bad.status.flags & StatusFlag.NAN_SEEN and bad.status.flags & StatusFlag.LEARNING_FROZEN
    weights = policy.dmdc_filter.weights.copy()
    later = policy.act(_observation(1.32, [0.0, 0.9, 0.0]))
    assert later.status.flags & StatusFlag.LEARNING_FROZEN
    for k in range(12):
        policy.act(_observation(1.34 + 0.02 * k, [0.0, 0.9, 0.0]))
    assert np.array_equal(policy.dmdc_filter.weights, weights)


def test_switches_turn_finetuning_and_mpc_on_during_a_run(models):
    policy = _policy(models, follow_switches=True, mlp_filter=FinetuneConfig(settle_s=0.0))  # learn at once
    off = OperatorSwitches()
    for k in range(12):
        output = policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.8, 0.0], off))
    assert np.all(output.tape == 0.0) and output.status.mlp_gain_norm == 0.0
    on = OperatorSwitches(adaptation_enable=True, mlp_finetune=True, dmdc_finetune=True)
    for k in range(12):
        output = policy.act(_observation(1.3 + 0.02 * k, [0.0, 0.8, 0.0], on))
    assert output.status.mlp_gain_norm > 0.0 and output.status.dmdc_gain_norm > 0.0
    filters = output.status.filters
    assert filters.dmdc_covariance_trace == policy.dmdc_filter.covariance_trace > 0.0
    assert filters.mlp_weight_norm == policy.mlp.filter.weight_norm > 0.0
    assert output.status.flags & StatusFlag.MLP_FINETUNE_ON and output.status.flags & StatusFlag.DMDC_FINETUNE_ON
    assert np.any(output.tape != 0.0)


def test_robot_not_walking_holds(models):
    output = _policy(models).act(_observation(1.0, [0.0, 0.5, 0.0], ok=False))
    assert output.status.mode == AdapterMode.SAFETY_HOLD and np.all(output.tape == 0.0)


def test_missing_or_wrong_model_file_fails_at_start_up_naming_the_file(models, tmp_path):
    with pytest.raises(ArtifactFileError, match="absent.npz"):
        FrameworkPolicy(FrameworkConfig(mlp_model=str(tmp_path / "absent.npz"), use_mpc=False))
    save_dmdc(tmp_path / "small.npz", DmdcModel(np.eye(4), np.ones((4, 2)), np.eye(6)))
    with pytest.raises(ValueError, match="small.npz.*refit"):
        FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), dmdc_model=str(tmp_path / "small.npz")))
    with pytest.raises(ArtifactFileError, match="mlp.npz"):  # an MLP file given as the DMDc model
        FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), dmdc_model=str(models / "mlp.npz")))


def test_unknown_policy_config_key_is_an_error(models):
    with pytest.raises(ValueError, match="unknown key 'mlp_modle'"):
        make_policy("mpc", {"mlp_modle": "x"})


def test_a_skipped_adapter_period_is_not_learned_as_one_transition(models):
    """A state lost in real-time mode must not give the DMDc filter a 40 ms step labelled 20 ms."""
    policy = _policy(models, dmdc_finetune=True)
    for k in range(12):
        policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.8, 0.0]))
    updates = policy.dmdc_filter.num_updates
    assert updates > 0
    policy.act(_observation(1.0 + 0.02 * 13, [0.0, 0.8, 0.0]))  # tick 12 never arrived
    assert policy.dmdc_filter.num_updates == updates
    assert not policy.embedding.ready  # the delay embedding restarts after the gap


def test_mlp_window_is_taken_by_time_stamp(models):
    policy = FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), use_mpc=False))
    full = _observation(1.0, [0.0, 0.5, 0.0])
    keep = np.ones(HISTORY, dtype=bool)
    keep[-26] = False  # drop the state 50 ms back: one of the MLP's 100 Hz samples
    gappy = StateHistory(*(np.asarray(field)[keep] for field in (full.history.time_s, full.history.command_operator,
                                                                full.history.command_total,
                                                                full.history.contact_phase, full.history.velocity)))
    output = policy.act(dataclasses.replace(full, history=gappy))
    assert output.status.mode == AdapterMode.WARMING_UP


def test_harm_guard_is_on_by_default_and_holds_zero_tapes_while_settling(models):
    policy = _policy(models, dmdc_finetune=True, harm_guard=HarmGuardConfig(hold_s=1.0))
    weights = policy.dmdc_filter.weights.copy()
    for k in range(30):
        output = policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.5, 0.0]))
    assert np.all(output.tape == 0.0) and output.status.mode == AdapterMode.SAFETY_HOLD
    assert output.status.flags & StatusFlag.GUARD_SETTLING and output.status.flags & StatusFlag.GUARD_DISENGAGED
    assert output.status.flags & StatusFlag.LEARNING_FROZEN and output.status.reason == "harm guard: settling"
    assert np.array_equal(policy.dmdc_filter.weights, weights)
    assert FrameworkConfig().harm_guard.enabled


def test_harm_guard_fades_the_tape_in_then_learning_runs(models):
    policy = _policy(models, dmdc_finetune=True, harm_guard=HarmGuardConfig(hold_s=0.2, fade_in_s=0.2))
    outputs = [policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.5, 0.0])) for k in range(40)]
    peaks = [np.max(np.abs(o.tape[0])) for o in outputs]
    engaged = [k for k, o in enumerate(outputs) if o.status.mode == AdapterMode.ADAPTING]
    assert engaged and outputs[-1].status.flags & StatusFlag.DMDC_FINETUNE_ON
    assert not outputs[-1].status.flags & StatusFlag.LEARNING_FROZEN
    first = engaged[0]
    assert 0.0 < peaks[first] < peaks[first + 5]  # ramped, not stepped


def test_error_beyond_the_limit_reports_its_reason(models):
    policy = _policy(models, max_error=0.1)
    output = policy.act(_observation(1.0, [0.0, 5.0, 0.0]))
    assert output.status.mode == AdapterMode.SAFETY_HOLD and np.all(output.tape == 0.0)
    assert output.status.reason.startswith("error") and output.status.flags & StatusFlag.LEARNING_FROZEN


def test_out_of_range_state_zeroes_the_tape_and_freezes_learning(models):
    """A finite but absurd velocity (1e6 m/s) is out of range: zero tape, learning frozen, weights kept."""
    policy = _policy(models, mlp_finetune=True, dmdc_finetune=True)
    for k in range(12):
        policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.9, 0.0]))
    weights = policy.dmdc_filter.weights.copy()
    bad = policy.act(_observation(1.3, [0.0, 1e6, 0.0]))
    assert np.all(bad.tape == 0.0) and bad.status.flags & StatusFlag.LEARNING_FROZEN
    assert not bad.status.flags & StatusFlag.NAN_SEEN
    for k in range(12):
        policy.act(_observation(1.32 + 0.02 * k, [0.0, 0.9, 0.0]))
    assert np.array_equal(policy.dmdc_filter.weights, weights)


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
