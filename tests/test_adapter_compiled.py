"""The adapter's compiled kernels against their numpy oracles: MLP estimate and inversion, RLS update, MPC build."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from adapter import mlp_kernel
from adapter.dmdc import load_dmdc
from adapter.dmdc_mpc import build_dmdc_mpc
from adapter.framework_config import FrameworkConfig
from adapter.mlp_finetune import FinetunedSteadyStateEstimator
from adapter.mlp_numpy import MlpNumpy, load_mlp_numpy
from adapter.rls import RecursiveLeastSquares, RlsConfig
from adapter.steady_state_mlp import load_mlp

LIMIT = np.array([0.5, 0.5, 0.4])
ROUNDING = 1e-12  # the kernels do the numpy path's operations: they may differ only in summation order


def _pair(seed: int = 2):
    """A numpy and a compiled estimator on the shipped MLP, both with the same non-zero learnt correction."""
    network, _ = load_mlp_numpy(FrameworkConfig().mlp_model)
    pair = [FinetunedSteadyStateEstimator(network, FrameworkConfig().mlp_filter, compiled=c) for c in (False, True)]
    correction = 0.05 * np.random.default_rng(seed).normal(size=pair[0].filter.weights.shape)
    for estimator in pair:
        estimator.filter._weights[:] = correction
    return pair


def _histories(rng):
    """A trotting-like command and contact-phase history (H+1 = 11 rows)."""
    command = [rng.uniform(-0.5, 0.5), rng.uniform(0.0, 1.5), rng.uniform(-0.3, 0.3)]
    commands = np.tile(command, (11, 1)) + 0.01 * rng.normal(size=(11, 3))
    phase = (rng.uniform() + np.arange(11) * 0.02) % 1.0
    contacts = np.column_stack([phase, (phase + 0.5) % 1, (phase + 0.5) % 1, phase])
    return commands, contacts


def test_torch_free_loader_gives_the_same_network_as_the_torch_one():
    path = FrameworkConfig().mlp_model
    numpy_only, _ = load_mlp_numpy(path)
    via_torch = MlpNumpy(load_mlp(path)[0])
    observation = np.random.default_rng(0).normal(0.5, 1.0, numpy_only.config.input_dim)
    assert np.array_equal(numpy_only.predict(observation), via_torch.predict(observation))


def test_the_framework_policy_does_not_import_torch():
    code = ("import sys; from adapter.policy import make_policy; make_policy('mpc+finetune'); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


def test_compiled_estimate_equals_numpy():
    reference, compiled = _pair()
    rng = np.random.default_rng(1)
    for _ in range(30):
        commands, contacts = _histories(rng)
        a, b = reference.estimate_for(commands, contacts), compiled.estimate_for(commands, contacts)
        for field in ("velocity", "pretrained_velocity", "features"):
            np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=0, atol=ROUNDING)


def test_compiled_inversion_equals_numpy():
    reference, compiled = _pair()
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(30):
        commands, contacts = _histories(rng)
        target, start = rng.normal(0.0, 0.5, 3), rng.uniform(-0.2, 0.2, 3)
        a = reference.command_offset_for(commands, contacts, target, start, LIMIT, 2)
        b = compiled.command_offset_for(commands, contacts, target, start, LIMIT, 2)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10)  # a finite difference over 0.01 scales rounding by 100
        moved += np.max(np.abs(a - start)) > 1e-3
    assert moved > 20  # the inversion did move du in most cases


def test_analytic_jacobian_is_the_derivative():
    reference, compiled = _pair()
    kernel, rng, step = compiled._kernel, np.random.default_rng(4), 1e-6
    for _ in range(20):
        commands, contacts = _histories(rng)
        offset = rng.uniform(-0.2, 0.2, 3)
        observation = np.concatenate([(commands + offset).ravel(), contacts.ravel()])
        first = mlp_kernel._affine(kernel.net[0], kernel.net[1], kernel.net[4][0], observation)
        jacobian = mlp_kernel._analytic_jacobian(first, kernel.shift_map, *kernel.net, kernel.head_weight,
                                                 compiled.filter.weights, False)
        central = np.column_stack([
            (reference.estimate_for(commands + offset + step * e, contacts).velocity
             - reference.estimate_for(commands + offset - step * e, contacts).velocity) / (2 * step)
            for e in np.eye(3)])
        np.testing.assert_allclose(jacobian, central, rtol=0, atol=1e-7)


def test_analytic_jacobian_needs_the_compiled_path():
    with pytest.raises(ValueError, match="compiled"):
        FrameworkConfig(reference_jacobian="analytic", compiled=False)


def test_compiled_rls_equals_numpy_with_trace_caps_and_skips():
    rng = np.random.default_rng(5)
    p, q = 33, 30
    config = RlsConfig(process_noise=0.05, measurement_noise=1.0, max_covariance_trace=31.0)
    start_weights, start_covariance = rng.normal(size=(p, q)), np.eye(p)
    filters = [RecursiveLeastSquares(start_weights, start_covariance, config, compiled=c) for c in (False, True)]
    for step in range(300):
        features, target = rng.normal(size=p), rng.normal(size=q)
        if step % 50 == 7:
            features[3] = np.nan
        results = [f.update(features, target) for f in filters]
        assert results[0] == results[1]
    reference, compiled = filters
    assert reference.num_trace_clips > 0 and reference.num_skipped == compiled.num_skipped == 6
    assert compiled.last_skip_reason == reference.last_skip_reason
    assert reference.num_trace_clips == compiled.num_trace_clips and reference.num_updates == compiled.num_updates
    np.testing.assert_allclose(compiled.weights, reference.weights, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.covariance, reference.covariance, rtol=0, atol=1e-12)
    assert np.array_equal(compiled.covariance, compiled.covariance.T)  # exactly symmetric, as the numpy path keeps it
    for name in ("covariance_trace", "weight_norm", "last_gain_norm", "last_correction_fraction"):
        assert getattr(compiled, name) == pytest.approx(getattr(reference, name), rel=1e-12)


def test_compiled_condensed_matrices_and_bounds_equal_numpy():
    model = load_dmdc(FrameworkConfig().dmdc_model)
    config = FrameworkConfig().mpc
    reference, compiled = (build_dmdc_mpc(model, config, compiled=c) for c in (False, True))
    rng = np.random.default_rng(6)
    for _ in range(5):
        A = model.A + 0.01 * rng.normal(size=model.A.shape)
        for mpc in (reference, compiled):
            mpc.set_model(A, model.B)
        scale = np.max(np.abs(reference._hessian))
        np.testing.assert_allclose(compiled._hessian, reference._hessian, rtol=0, atol=ROUNDING * scale)
        np.testing.assert_allclose(compiled._linear_map, reference._linear_map, rtol=0, atol=ROUNDING * scale)
        assert np.array_equal(compiled._hessian, compiled._hessian.T)
        z, playing = rng.normal(size=model.state_dim), rng.uniform(-0.3, 0.3, 3)
        for changing in (False, True):
            a = reference._qp_vectors(z, playing, changing)
            b = compiled._qp_vectors(z, playing, changing)
            np.testing.assert_allclose(b[0], a[0], rtol=0, atol=ROUNDING * scale)
            assert np.array_equal(b[1], a[1]) and np.array_equal(b[2], a[2])


def _first_within(times, now_s, history_steps, tolerance_s):
    """The window search before lost states were stood in for (first row at or after wanted - tolerance): the
    oracle the nearest-row search must equal at the exact-instant tolerance."""
    from adapter.mlp_windows import MLP_RATE_HZ

    wanted = now_s - np.arange(history_steps, -1, -1) / MLP_RATE_HZ
    rows = np.searchsorted(times, wanted - tolerance_s)
    if rows[-1] >= len(times) or np.any(np.abs(times[np.minimum(rows, len(times) - 1)] - wanted) > tolerance_s):
        return None
    return rows


@pytest.mark.parametrize("tolerance_s", [1e-4, 2.1e-3], ids=["exact instant", "one robot state"])
def test_compiled_sample_rows_equal_numpy_with_gaps_and_missing_samples(tolerance_s):
    from adapter.mlp_windows import MLP_RATE_HZ, sample_rows

    rng = np.random.default_rng(7)
    found = missing = 0
    for _ in range(200):
        times = np.round(np.arange(200) * 0.002 + rng.uniform(0.0, 5.0), 6)
        times = np.delete(times, rng.choice(200, rng.integers(0, 12), replace=False))  # states lost on the link
        now = times[-1] - rng.choice([0.0, 0.0, 0.002, 0.35])
        expected = sample_rows(times, now, 10, tolerance_s)
        rows, ok = mlp_kernel.sample_rows(times, now, 10, MLP_RATE_HZ, tolerance_s)
        assert ok == (expected is not None)
        if ok:
            assert np.array_equal(rows, expected)
        if tolerance_s < 1e-3:  # at the exact instant the nearest row is the one the earlier search found
            oracle = _first_within(times, now, 10, tolerance_s)
            assert (oracle is None) == (expected is None) and (oracle is None or np.array_equal(oracle, expected))
        found, missing = found + ok, missing + (not ok)
    assert found > 50 and missing > 20


def test_the_numpy_path_loads_no_numba_even_on_warm_daqp():
    code = ("import sys, numpy as np; from adapter.policy import make_policy; "
            "p = make_policy('mpc+finetune', {'compiled': False}); assert p.config.mpc.solver == 'warm_daqp'; "
            "r = p.mpc.solve(np.full(p.mpc.state_dim, 0.3)); assert r.status == 'solved'; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


@njit
def _affine_columns_first(weights, biases, row, columns):
    """`mlp_kernel._affine_columns` as first written (kept as its oracle): each product added into memory."""
    out, width, weight_at, bias_at = row[0], row[1], row[2], row[3]
    count = columns.shape[1]
    value = np.zeros((out, count))
    for unit in range(out):
        start = weight_at + unit * width
        for j in range(width):
            weight = weights[start + j]
            for c in range(count):
                value[unit, c] += weight * columns[j, c]
        for c in range(count):
            value[unit, c] += biases[bias_at + unit]
    return value


def test_affine_columns_in_registers_equal_the_first_loops_to_the_bit():
    weights, biases, _, _, layout, _ = mlp_kernel.CompiledMlp(load_mlp_numpy(FrameworkConfig().mlp_model)[0]).net
    rng = np.random.default_rng(3)
    for row in layout[1:]:
        for count in range(1, 10):  # four at a time, and the rest one by one
            columns = rng.normal(size=(row[1], count)) * 10.0 ** rng.uniform(-3, 3, size=(row[1], count))
            expected = _affine_columns_first(weights, biases, row, columns)
            assert np.array_equal(mlp_kernel._affine_columns(weights, biases, row, columns), expected)
