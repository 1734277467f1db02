"""Shared by the framework policy tests: synthetic models on disk, observations, a policy on them."""

import dataclasses

import numpy as np
import torch

from adapter.dmdc import DmdcModel, save_dmdc
from adapter.framework_config import FrameworkConfig
from adapter.framework_policy import FrameworkPolicy
from adapter.harm_guard import HarmGuardConfig
from adapter.policy import Observation, OperatorSwitches, StateHistory
from adapter.steady_state_mlp import MlpConfig, SteadyStateMlp, save_mlp

HISTORY = 100  # states at 500 Hz
NO_GUARD = HarmGuardConfig(enabled=False)  # tests of the MPC and learning mechanics


def write_models(folder):
    """A small trained-looking MLP and a stable DMDc model written to ``folder`` (mlp.npz, dmdc.npz)."""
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


def observation(t: float, velocity, switches=OperatorSwitches(), ok=True) -> Observation:
    command = np.array([0.0, 1.0, 0.0])
    times = t - np.arange(HISTORY)[::-1] * 0.002
    phases = (times[:, None] / 0.26 + np.array([0.25, 0.75, 0.75, 0.25])) % 1.0
    history = StateHistory(times, np.tile(command, (HISTORY, 1)), np.tile(command, (HISTORY, 1)), phases,
                           np.tile(velocity, (HISTORY, 1)))
    return Observation(t, int(t * 500), command, command, phases[-1], np.asarray(velocity, float), np.zeros(3),
                       switches, ok, history)


def with_states_kept(observation: Observation, keep: np.ndarray) -> Observation:
    """``observation`` with only the history states where ``keep`` is true (the others lost on the link)."""
    history = observation.history
    fields = {f.name: np.asarray(getattr(history, f.name))[keep] for f in dataclasses.fields(history)}
    return dataclasses.replace(observation, history=dataclasses.replace(history, **fields))


def framework_policy(models, **options) -> FrameworkPolicy:
    options.setdefault("harm_guard", NO_GUARD)
    return FrameworkPolicy(FrameworkConfig(mlp_model=str(models / "mlp.npz"), dmdc_model=str(models / "dmdc.npz"),
                                           **options))


