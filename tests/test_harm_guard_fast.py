"""The fast harm guard (rings, compiled measures) against the numpy guard, its oracle: every output, every tick.

Compared bit for bit on each tick: each sign's measure (GuardMeasures), the gains over the tape and the tape
scaled by them, engaged, the reasons and their text, and the state (gain, hold clocks, slip hold, latched signs, attitude baseline).
Over the recorded sequences (tests/data/guard_*.npz), synthetic sequences that reach every branch (lost
and repeated states, NaN attitude, windows longer than numpy's pairwise block, no time history), the
kernel taking over mid-sequence, and closed-loop runs of the `mpc+finetune` policy with the kicks.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from adapter import guard_kernel
from adapter.harm_guard import GuardReason, HarmGuard, HarmGuardConfig
from adapter.harm_guard_fast import FastHarmGuard
from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.bench.adapter_qp_problems import _kick_schedule
from tools.pipeline.closed_loop import constant_command, run_closed_loop

DATA = pathlib.Path(__file__).parent / "data"
BOUNDS = np.array([0.5, 0.5, 0.4])  # FrameworkConfig's MPC |du| box
STEP_S = 0.02
HORIZON = 10
CONFIGS = {  # the default, and options that reach the other branches
    "default": HarmGuardConfig(),
    "startup slip hold, short holds": HarmGuardConfig(startup_slip_hold_s=3.0, hold_s=0.3, slip_hold_s=0.5),
    "long window (past numpy's pairwise block)": HarmGuardConfig(window_s=3.1, gait_cycle_s=0.5),
    "sensitive": HarmGuardConfig(large_offset_level=0.1, max_reversals=1, error_growth_ratio=1.2,
                                 min_error_energy=0.0, max_slip_acceleration=2.0, attitude_growth_rad=0.01),
}


def _state(guard) -> tuple:
    """Everything the guard carries from one tick to the next."""
    baseline = None if guard.baseline is None else tuple(guard.baseline)
    return (guard.gain, guard.engaged, guard.ever_engaged, guard.clear_since_s, guard.last_slip_s,
            guard.slip_hold_now_s, int(guard.latched), baseline)


def _same_floats(a, b) -> bool:
    """Equal to the bit, NaN equal to NaN."""
    return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True)


def _check_tick(oracle, fast, expected, got, where: str) -> None:
    """One tick's outputs and states equal."""
    assert _same_floats(oracle.measures, fast.measures), f"{where}: measures {oracle.measures} != {fast.measures}"
    assert np.array_equal(expected.gains, got.gains), f"{where}: gains"
    assert (expected.engaged, int(expected.reasons), expected.text) == (got.engaged, int(got.reasons), got.text), where
    assert isinstance(got.reasons, GuardReason)
    assert _state(oracle)[:-1] == _state(fast)[:-1], f"{where}: state {_state(oracle)} != {_state(fast)}"
    assert _same_floats(oracle.baseline, fast.baseline), f"{where}: baseline"


def _replay(ticks, config: HarmGuardConfig, kernel_from: int = 0) -> dict[int, int]:
    """Run the oracle and a fast guard (kernel from tick ``kernel_from``) on ``ticks``; how often each sign showed."""
    oracle, fast = HarmGuard(config, BOUNDS, STEP_S), FastHarmGuard(config, BOUNDS, STEP_S)
    seen: dict[int, int] = {}
    for i, args in enumerate(ticks):
        if i == kernel_from:
            fast.use_kernel(guard_kernel)
        expected, got = oracle.update(*args), fast.update(*args)
        _check_tick(oracle, fast, expected, got, f"tick {i}")
        expected_scaled, expected_nonzero = oracle.apply(expected, args[1])
        for tape in (args[1], args[1].copy()):  # the update's own tape (scaled in its kernel call), and another
            scaled, nonzero = fast.apply(got, tape)
            assert np.array_equal(scaled, expected_scaled) and nonzero == expected_nonzero, f"tick {i}: scaled tape"
        for reason in GuardReason:
            if reason and reason in expected.reasons:
                seen[int(reason)] = seen.get(int(reason), 0) + 1
    return seen


def _recorded(name: str) -> list[tuple]:
    """The guard's inputs, tick by tick, of a recorded sequence (test_harm_guard_recorded)."""
    data = np.load(DATA / name)
    return [(float(t), data["tape"][i], data["error"][i], data["rpy"][i], data["velocity_history"][i].astype(float),
             data["time_history"][i]) for i, t in enumerate(data["time_s"])]


def _synthetic(seed: int, ticks: int = 600) -> list[tuple]:
    """Chattering, growing and calm stretches, lost and repeated states; from seed 2 on NaN attitude now and then."""
    rng = np.random.default_rng(seed)
    out, velocity, times = [], np.tile([0.0, 1.0, 0.0], (120, 1)), np.arange(120) * 0.002
    for k in range(ticks):
        phase = (k // 60) % 4  # calm, chatter, error growth, slip
        lateral = [0.05 * rng.normal(), 0.4 * (-1) ** (k // 3), 0.35, 0.1][phase]
        tape = np.tile([0.3 * rng.normal(), 0.2 * rng.normal(), lateral], (HORIZON, 1))
        error = rng.normal(0.0, 0.05, 3) * (1.15 ** (k % 60) if phase == 2 else 1.0)
        rpy = np.array([0.05 + 0.2 * (phase == 2) * (k % 60) / 60, rng.normal(0, 0.02), 0.0])
        if seed >= 2 and rng.uniform() < 0.02:
            rpy[rng.integers(2)] = np.nan
        steps = rng.choice([0.002, 0.004, 0.0], size=10, p=[0.85, 0.1, 0.05])  # lost and repeated states
        new_times = times[-1] + np.cumsum(steps)
        swing = (3.0 if phase == 3 else 0.2) * rng.normal(size=(10, 2))
        velocity = np.vstack([velocity[10:], np.column_stack([np.zeros(10), 1.0 + swing])])
        times = np.concatenate([times[10:], new_times])
        out.append((k * STEP_S, tape, error, rpy, velocity.copy(), times.copy() if seed % 2 else None))
    return out


@pytest.mark.parametrize("name", ["guard_slippery_kick_fall.npz", "guard_load_startup.npz", "guard_gravity_sway.npz"])
@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_fast_guard_equals_the_numpy_guard_on_the_recorded_sequences(name, config):
    seen = _replay(_recorded(name), config)
    if name.startswith("guard_slippery") and config == CONFIGS["default"]:  # every sign trips on it
        assert set(seen) >= {int(r) for r in (GuardReason.CHATTER, GuardReason.ERROR_GROWTH, GuardReason.ATTITUDE,
                                               GuardReason.SLIP)}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_fast_guard_equals_the_numpy_guard_on_synthetic_sequences(seed, config):
    seen = _replay(_synthetic(seed), config)
    if config == CONFIGS["sensitive"] and seed < 2:
        assert len(seen) == 5  # every sign and the settling hold


def test_the_kernel_takes_over_mid_sequence_with_the_same_outputs():
    _replay(_recorded("guard_slippery_kick_fall.npz"), HarmGuardConfig(), kernel_from=70)
    _replay(_synthetic(5), HarmGuardConfig(), kernel_from=301)


def test_the_numpy_path_of_the_fast_guard_equals_the_oracle():
    _replay(_synthetic(6), CONFIGS["sensitive"], kernel_from=10**9)  # never takes the kernel


def test_the_slip_measure_equals_the_oracle_on_its_own():
    fast = FastHarmGuard(HarmGuardConfig(), BOUNDS, STEP_S, guard_kernel)
    oracle = HarmGuard(HarmGuardConfig(), BOUNDS, STEP_S)
    for args in _synthetic(7, 200):
        velocity, times = args[4], args[5]
        assert fast.slip_acceleration(velocity, times) == oracle.slip_acceleration(velocity, times)
    assert fast.slip_acceleration(np.ones((5, 3)), np.zeros(5)) == oracle.slip_acceleration(np.ones((5, 3)), np.zeros(5))


class _TwinGuard:
    """The policy's fast guard, with the oracle run beside it on the same inputs and checked every tick."""

    def __init__(self, fast: FastHarmGuard):
        self.fast, self.oracle = fast, HarmGuard(fast.config, fast.bounds, fast.step_s)
        self.ticks, self.reasons = 0, 0

    @property
    def engaged(self) -> bool:
        return self.fast.engaged

    def reset(self) -> None:
        self.fast.reset()
        self.oracle.reset()

    def update(self, *args):
        expected, got = self.oracle.update(*args), self.fast.update(*args)
        _check_tick(self.oracle, self.fast, expected, got, f"closed-loop tick {self.ticks}")
        self.ticks, self.reasons = self.ticks + 1, self.reasons | int(expected.reasons)
        return got

    def apply(self, decision, tape):
        scaled, nonzero = self.fast.apply(decision, tape)
        expected, expected_nonzero = self.oracle.apply(decision, tape)
        assert np.array_equal(scaled, expected) and nonzero == expected_nonzero
        return scaled, nonzero


def _closed_loop(config: dict, friction: float | None = None, run_s: float = 6.0) -> tuple[np.ndarray, _TwinGuard]:
    """Tapes of an `mpc+finetune` run at 1 m/s with the kicks, the guard checked against its oracle each tick."""
    overrides = {"disturbances": {"impulses": _kick_schedule()}}
    if friction is not None:
        overrides["robot"] = {"ground_friction": friction}
    sim = build_simulation(load_scenario(overrides=overrides), seed=0)
    sim.reset()
    policy = make_policy("mpc+finetune", config)
    twin = policy.guard = _TwinGuard(policy.guard) if isinstance(policy.guard, FastHarmGuard) else policy.guard
    tapes = []

    class _Recorder:
        reset = policy.reset

        def act(self, observation):
            output = policy.act(observation)
            tapes.append(output.tape.copy())
            return output

    run_closed_loop(sim, _Recorder(), constant_command([0.0, 1.0, 0.0]), run_s)
    return np.array(tapes), twin


@pytest.mark.parametrize("friction", [None, 0.3], ids=["default ground", "friction 0.3"])
def test_closed_loop_fast_guard_equals_the_oracle_every_tick_and_tapes_are_identical(friction):
    tapes, twin = _closed_loop({}, friction)
    assert isinstance(twin, _TwinGuard) and twin.fast.kernel is guard_kernel
    assert twin.ticks > 250 and twin.reasons & int(GuardReason.SETTLING)
    if friction is not None:  # the kicks on slippery ground trip signs after the start-up
        assert twin.reasons & ~int(GuardReason.SETTLING)
    oracle_tapes, oracle_guard = _closed_loop({"harm_guard": {"compiled": False}}, friction)
    assert type(oracle_guard) is HarmGuard
    assert np.max(np.abs(tapes)) > 0.1
    np.testing.assert_array_equal(tapes, oracle_tapes)


def test_the_policy_builds_the_guard_its_config_asks_for():
    assert isinstance(make_policy("mpc+finetune").guard, FastHarmGuard)
    assert make_policy("mpc+finetune").guard.kernel is guard_kernel
    assert type(make_policy("mpc+finetune", {"harm_guard": {"compiled": False}}).guard) is HarmGuard
    assert type(make_policy("mpc+finetune", {"compiled": False}).guard) is HarmGuard  # the old tick: no numba
