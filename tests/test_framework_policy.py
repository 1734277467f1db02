"""The adaptation framework as an adapter policy: switches, safety, model files (synthetic models)."""

import numpy as np
import pytest

from adapter.artifact_io import ArtifactFileError
from adapter.dmdc import DmdcModel, save_dmdc
from adapter.framework_config import FrameworkConfig
from adapter.framework_policy import FrameworkPolicy
from adapter.harm_guard import HarmGuardConfig
from adapter.mlp_finetune import FinetuneConfig
from adapter.policy import AdapterMode, OperatorSwitches, StatusFlag, make_policy
from tests.framework_policy_support import HISTORY, write_models
from tests.framework_policy_support import framework_policy as _policy
from tests.framework_policy_support import observation as _observation
from tests.framework_policy_support import with_states_kept


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Synthetic models on disk for this module's policies."""
    return write_models(tmp_path_factory.mktemp("models"))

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


def _without_states(observation, *back: int):
    """``observation`` with the history states ``back`` rows from the newest removed (lost on the link)."""
    keep = np.ones(HISTORY, dtype=bool)
    keep[list(back)] = False
    return with_states_kept(observation, keep)


def test_a_lost_window_state_is_stood_in_for_by_its_neighbour_and_a_lost_run_of_three_waits(models):
    """The state 50 ms back is one of the MLP's 100 Hz samples: lost alone, the state 2 ms beside it stands in;
    lost with both neighbours, nothing is within one robot period and the tick waits (WARMING_UP)."""
    full = _observation(1.0, [0.0, 0.5, 0.0])
    config = FrameworkConfig(mlp_model=str(models / "mlp.npz"), use_mpc=False)
    exact = FrameworkPolicy(config).act(full)
    one_lost = FrameworkPolicy(config).act(_without_states(full, -26))
    assert one_lost.status.mode == AdapterMode.ESTIMATING
    assert np.allclose(one_lost.status.velocity_steady_state, exact.status.velocity_steady_state, atol=0.05)
    three_lost = FrameworkPolicy(config).act(_without_states(full, -25, -26, -27))
    assert three_lost.status.mode == AdapterMode.WARMING_UP


def test_a_tick_one_robot_state_late_still_follows_the_last_by_one_period(models):
    """Its boundary state lost, a tick comes on the next state, 22 ms after the last: still one transition."""
    policy = _policy(models, dmdc_finetune=True)
    for k in range(12):
        policy.act(_observation(1.0 + 0.02 * k, [0.0, 0.8, 0.0]))
    updates = policy.dmdc_filter.num_updates
    policy.act(_observation(1.0 + 0.02 * 12 + 0.002, [0.0, 0.8, 0.0]))
    assert policy.embedding.ready and policy.dmdc_filter.num_updates == updates + 1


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
