"""The adapter's policy interface: an observation of the robot in, a delta_u tape and status out.

A policy sees only plain values (``Observation``), never LCM types or MuJoCo. The adapter loop
calls ``act`` once per adapter tick (50 Hz of robot time) with the state it answers, and ``reset``
when the robot (re)starts. Policies take time from ``Observation.time_s`` and never read a clock.
New policies register a factory with ``register_policy`` and are built with ``make_policy``;
``passthrough`` (delta_u = 0, the paper's "without adaptation" baseline) is built in. A name of
the form ``module:factory`` that is not registered is a user's own policy: ``make_policy`` imports
the module (from the current directory or ``PYTHONPATH``), calls ``factory(config)`` and checks
that what it returns has ``reset()`` and ``act(observation)``; each failure is a ValueError saying
what was wrong and what to do.
"""

from __future__ import annotations

import enum
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from common.typed_config import from_mapping

COMMAND_SIZE = 3  # [omega_z rad/s, v_x m/s, v_y m/s]
NUM_LEGS = 4  # FR, FL, HR, HL


class AdapterMode(enum.IntEnum):
    """What the adapter is doing; values are adapter_status_t.MODE_*."""

    WAITING = 0  # no robot state yet, or the state is stale
    WARMING_UP = 1  # filling histories
    ESTIMATING = 2  # estimates run, zero tapes sent
    ADAPTING = 3  # non-zero tapes sent
    SAFETY_HOLD = 4  # safety check failed: zero tapes, learning frozen


class StatusFlag(enum.IntFlag):
    """adapter_status_t.FLAG_* bits a policy may set (the loop adds REPEATED_STATE itself)."""

    NONE = 0
    MLP_FINETUNE_ON = 1
    DMDC_FINETUNE_ON = 2
    LEARNING_FROZEN = 4
    NAN_SEEN = 8
    SOLVER_FAILED = 16
    # 32 is REPEATED_STATE, set by the adapter loop
    GUARD_DISENGAGED = 64  # do-no-harm guard: tape faded or fading to zero, learning frozen
    GUARD_SETTLING = 128  # ... waiting out its hold time before (re-)engaging
    GUARD_CHATTER = 256  # ... tripped by a saturated tape flipping sign
    GUARD_ERROR_GROWTH = 512  # ... tripped by the error growing while du acts
    GUARD_ATTITUDE = 1024  # ... tripped by roll or pitch beyond its limit
    GUARD_SLIP = 2048  # ... tripped by leg odometry accelerating faster than the body can


class TapeSource(enum.IntEnum):
    """What made a tape; values are command_tape_t.POLICY_*."""

    ZERO = 0
    DMDC_MPC = 1
    SCRIPTED = 2


@dataclass(frozen=True)
class OperatorSwitches:
    """The operator's switches (velocity_command_t flags)."""

    adaptation_enable: bool = False
    mlp_finetune: bool = False
    dmdc_finetune: bool = False
    estop: bool = False


@dataclass(frozen=True)
class StateHistory:
    """Recent robot states at the robot's rate (500 Hz), oldest first, ending with the answered one."""

    time_s: np.ndarray  # (n,) robot time, s
    command_operator: np.ndarray  # (n, 3) u
    command_total: np.ndarray  # (n, 3) u + delta_u executed
    contact_phase: np.ndarray  # (n, 4) paper's phase c in [0, 1)
    velocity: np.ndarray  # (n, 3) [omega_z world, v_x body, v_y body]

    def __len__(self) -> int:
        return len(self.time_s)


@dataclass(frozen=True)
class Observation:
    """What a policy sees at one adapter tick."""

    time_s: float  # robot time of the answered state, s
    sequence: int  # robot_state_t.sequence answered
    command_operator: np.ndarray  # (3,) u [rad/s, m/s, m/s], heading frame
    command_total: np.ndarray  # (3,) u + delta_u being executed
    contact_phase: np.ndarray  # (4,) FR, FL, HR, HL
    velocity: np.ndarray  # (3,) estimate [omega_z world rad/s, v_x body m/s, v_y body m/s]
    rpy: np.ndarray  # (3,) roll, pitch, yaw, rad
    switches: OperatorSwitches  # latest operator switches
    robot_ok: bool  # robot status is OK (walking, not fallen or e-stopped)
    history: StateHistory  # states since a while ago, at 500 Hz, for histories such as the MLP's


@dataclass(frozen=True)
class FilterFigures:
    """Size of the finetuning filters' state: covariance traces and weight norms (zeros without filters)."""

    mlp_covariance_trace: float = 0.0  # trace(P_MLP)
    dmdc_covariance_trace: float = 0.0  # trace(P) of the DMDc filter
    mlp_weight_norm: float = 0.0  # ||C||_F, the MLP last-layer correction
    dmdc_weight_norm: float = 0.0  # ||[A B]||_F


@dataclass(frozen=True)
class PolicyStatus:
    """Health and learning values reported on adapter_status_t (zeros when a policy has none)."""

    mode: AdapterMode = AdapterMode.ESTIMATING
    flags: StatusFlag = StatusFlag.NONE
    velocity_steady_state: np.ndarray = field(default_factory=lambda: np.zeros(COMMAND_SIZE))  # v_ss_hat
    error: np.ndarray = field(default_factory=lambda: np.zeros(COMMAND_SIZE))  # v_ss_hat - v
    solve_time_ms: float = 0.0  # time the policy measured for its solver, if it measured one
    mlp_gain_norm: float = 0.0
    dmdc_gain_norm: float = 0.0
    filters: FilterFigures = field(default_factory=FilterFigures)  # size of the learned state
    reason: str = ""  # why tapes are held or faded, for logs (the flags carry it on the wire)


@dataclass(frozen=True)
class PolicyOutput:
    """A policy's answer to one observation."""

    tape: np.ndarray  # (H, 3) delta_u for the next H adapter periods, [rad/s, m/s, m/s]
    status: PolicyStatus = field(default_factory=PolicyStatus)
    source: TapeSource = TapeSource.ZERO


@runtime_checkable
class Policy(Protocol):
    """What the adapter loop needs of a policy."""

    def reset(self) -> None:
        """Forget everything learned from the current robot run."""

    def act(self, observation: Observation) -> PolicyOutput:
        """The tape answering ``observation``."""


@dataclass(frozen=True)
class PassthroughConfig:
    """Options of the passthrough policy."""

    horizon_steps: int = 10  # H_mpc: tape length in adapter periods


class PassthroughPolicy:
    """delta_u = 0: the base controller alone (paper's "without adaptation")."""

    def __init__(self, config: PassthroughConfig):
        if config.horizon_steps < 1:
            raise ValueError(f"horizon_steps must be at least 1, got {config.horizon_steps}")
        self.config = config

    def reset(self) -> None:
        """Nothing to forget."""

    def act(self, observation: Observation) -> PolicyOutput:
        """A zero tape; reports the measured velocity."""
        status = PolicyStatus(mode=AdapterMode.ESTIMATING)
        return PolicyOutput(np.zeros((self.config.horizon_steps, COMMAND_SIZE)), status, TapeSource.ZERO)


def build_passthrough(raw: Mapping[str, Any]) -> PassthroughPolicy:
    """The passthrough policy from its config mapping."""
    return PassthroughPolicy(from_mapping(PassthroughConfig, dict(raw), source="policy 'passthrough' config"))


PolicyFactory = Callable[[Mapping[str, Any]], Policy]

# Built-in policies: a factory, or "module:function" imported only when that policy is made, so
# heavy policies (torch, solvers) cost nothing to the others. Add the paper's framework here.
_BUILT_IN: dict[str, PolicyFactory | str] = {
    "passthrough": build_passthrough,
    "mlp": "adapter.framework_build:build_mlp",
    "mpc": "adapter.framework_build:build_mpc",
    "mpc+finetune": "adapter.framework_build:build_mpc_finetune",
}
_registered: dict[str, PolicyFactory | str] = {}


def register_policy(name: str, factory: PolicyFactory | str) -> None:
    """Make ``make_policy(name, config)`` call ``factory`` (a callable or "module:function")."""
    if name in _BUILT_IN or (name in _registered and _registered[name] is not factory):
        raise ValueError(f"a policy named {name!r} is already registered")
    _registered[name] = factory


def policy_names() -> list[str]:
    """Names ``make_policy`` accepts, sorted."""
    return sorted({**_BUILT_IN, **_registered})


def _resolve(factory: PolicyFactory | str) -> PolicyFactory:
    """A factory, importing it first when given as "module:function"."""
    if callable(factory):
        return factory
    module_name, _, function_name = factory.partition(":")
    return getattr(importlib.import_module(module_name), function_name)


def make_policy(name: str, config: Mapping[str, Any] | None = None) -> Policy:
    """Build policy ``name`` (registered, or a user's ``module:factory``) from a config mapping."""
    factories = {**_BUILT_IN, **_registered}
    if name in factories:
        return _resolve(factories[name])(dict(config or {}))
    if ":" in name:
        return _user_policy(name, dict(config or {}))
    raise ValueError(f"unknown policy {name!r}; known: {', '.join(policy_names())}, or your own as "
                     f"module:factory (a function taking the --policy-config mapping and returning a policy)")


def _user_policy(name: str, config: dict[str, Any]) -> Policy:
    """``factory(config)`` of ``module:factory``, checked to be a policy; ValueError saying what is wrong."""
    module_name, _, attribute = name.partition(":")
    if not module_name or not attribute.isidentifier():
        raise ValueError(f"policy {name!r}: give it as module:factory, e.g. my_policy:make_policy")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"policy {name!r}: cannot import module {module_name!r} ({error}); run from the directory "
                         f"that holds {module_name.replace('.', '/')}.py or add that directory to PYTHONPATH") from error
    factory = getattr(module, attribute, None)
    if not callable(factory):
        what = "has no attribute" if factory is None else "has a non-callable"
        raise ValueError(f"policy {name!r}: module {module_name!r} ({getattr(module, '__file__', '?')}) {what} "
                         f"{attribute!r}; define def {attribute}(config) returning the policy")
    policy = factory(config)
    if not isinstance(policy, Policy):
        raise ValueError(f"policy {name!r}: {attribute}(config) returned {type(policy).__name__}, not a policy; "
                         f"return an object with reset() and act(observation) -> PolicyOutput (adapter.policy.Policy)")
    return policy
