"""Recursive least squares: convergence, tracking, bounded covariance, safety, and the DMDc use."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.delay_embedding import Snapshots
from adapter.dmdc import fit_dmdc, rls_initial_covariance, split_stacked_weights
from adapter.rls import (SKIP_NON_FINITE_INPUT, RecursiveLeastSquares, RlsConfig, steady_state_correction,
                         tracked_fraction, tracking_measurement_noise)

NUM_FEATURES = 5
NUM_OUTPUTS = 2


def make_filter(process_noise=0.0, measurement_noise=1e-2, max_trace=None, initial_variance=10.0):
    config = RlsConfig(process_noise=process_noise, measurement_noise=measurement_noise, max_covariance_trace=max_trace)
    return RecursiveLeastSquares(
        np.zeros((NUM_FEATURES, NUM_OUTPUTS)), initial_variance * np.eye(NUM_FEATURES), config
    )


def test_converges_to_fixed_weights():
    rng = np.random.default_rng(0)
    true_weights = rng.standard_normal((NUM_FEATURES, NUM_OUTPUTS))
    rls = make_filter()
    for _ in range(2000):
        features = rng.standard_normal(NUM_FEATURES)
        assert rls.update(features, features @ true_weights + 0.1 * rng.standard_normal(NUM_OUTPUTS))
    assert np.max(np.abs(rls.weights - true_weights)) < 0.02
    assert rls.num_updates == 2000


def tracking_error(process_noise: float, seed: int = 1) -> float:
    """RMS weight error over the second half of a run with slowly drifting true weights."""
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((NUM_FEATURES, NUM_OUTPUTS))
    rls = make_filter(process_noise=process_noise)
    errors = []
    for step in range(3000):
        true_weights = base + np.sin(2 * np.pi * step / 1000)  # drifts by +-1 over the run
        features = rng.standard_normal(NUM_FEATURES)
        rls.update(features, features @ true_weights + 0.1 * rng.standard_normal(NUM_OUTPUTS))
        if step >= 1500:
            errors.append(np.sqrt(np.mean((rls.weights - true_weights) ** 2)))
    return float(np.mean(errors))


def test_tracks_drifting_weights_only_with_process_noise():
    with_drift_model = tracking_error(process_noise=1e-3)
    without = tracking_error(process_noise=0.0)
    assert with_drift_model < 0.08  # about 0.045; the drift itself is +-1
    assert without > 5 * with_drift_model


def test_covariance_stays_bounded_and_symmetric_under_unexciting_data():
    rls = make_filter(process_noise=1e-2, max_trace=100.0, initial_variance=1.0)
    features = np.array([1.0, 0.0, 0.0, 0.0, 0.0])  # excites one direction only
    for _ in range(20_000):  # unbounded, the four other variances would grow to 1 + 200
        rls.update(features, np.zeros(NUM_OUTPUTS))
    covariance = rls.covariance
    assert np.trace(covariance) <= 100.0 + 1e-9
    assert rls.num_trace_clips > 0
    assert np.array_equal(covariance, covariance.T)
    assert np.min(np.linalg.eigvalsh(covariance)) > 0.0
    assert np.all(np.isfinite(rls.weights))
    assert rls.covariance_trace == np.trace(covariance)
    assert np.isclose(rls.weight_norm, np.linalg.norm(rls.weights))


def test_gain_norm_is_the_norm_of_the_eq3_gain():
    rls = make_filter(measurement_noise=2.0, initial_variance=3.0)
    features = np.array([1.0, 2.0, 0.0, -1.0, 0.5])
    rls.update(features, np.ones(NUM_OUTPUTS))
    expected_gain = 3.0 * features / (2.0 + 3.0 * features @ features)
    assert np.isclose(rls.last_gain_norm, np.linalg.norm(expected_gain))
    assert np.isclose(rls.last_correction_fraction, features @ expected_gain)


def test_non_finite_updates_are_skipped_and_frozen_filter_does_not_move():
    rls = make_filter()
    before_weights, before_covariance = rls.weights.copy(), rls.covariance.copy()
    assert not rls.update(np.array([1.0, np.nan, 0.0, 0.0, 0.0]), np.zeros(NUM_OUTPUTS))
    assert not rls.update(np.ones(NUM_FEATURES), np.array([np.inf, 0.0]))
    assert rls.num_skipped == 2 and rls.last_skip_reason == SKIP_NON_FINITE_INPUT
    rls.frozen = True
    assert not rls.update(np.ones(NUM_FEATURES), np.ones(NUM_OUTPUTS))
    assert np.array_equal(rls.weights, before_weights)
    assert np.array_equal(rls.covariance, before_covariance)
    assert rls.num_updates == 0


def test_recursive_dmdc_moves_a_pretrained_model_to_a_changed_system():
    rng = np.random.default_rng(2)
    state_dim, input_dim = 4, 2
    old_a = 0.8 * np.eye(state_dim)
    old_b = rng.standard_normal((state_dim, input_dim))
    inputs = rng.standard_normal((state_dim + input_dim, 400))
    prior = fit_dmdc(Snapshots(inputs=inputs, next_states=old_a @ inputs[:state_dim] + old_b @ inputs[state_dim:]))
    assert np.allclose(prior.A, old_a)
    new_a = old_a + 0.1 * rng.standard_normal((state_dim, state_dim))
    rls = RecursiveLeastSquares(
        prior.stacked_weights(),
        rls_initial_covariance(prior, "inverse_gram", scale=1.0),
        RlsConfig(process_noise=1e-4, measurement_noise=1e-2),
    )
    state = rng.standard_normal(state_dim)
    for _ in range(3000):
        offset = rng.standard_normal(input_dim)
        next_state = new_a @ state + old_b @ offset
        rls.update(np.concatenate([state, offset]), next_state)
        state = np.clip(next_state, -5.0, 5.0)
    state_rows, input_rows = split_stacked_weights(rls.weights, state_dim)
    assert np.max(np.abs(state_rows.T - new_a)) < 1e-3
    assert np.max(np.abs(input_rows.T - old_b)) < 1e-3


def test_steady_state_theory_predicts_how_much_of_a_sinusoid_the_filter_follows():
    """The project's filter on a sinusoidal target: measured correction and tracked share as derived."""
    rng = np.random.default_rng(0)
    direction = np.append(rng.normal(size=16), 1.0)
    energy, period_s, frequency_hz = 17.0, 0.02, 1.0 / 3.0
    features = direction * np.sqrt(energy / (direction @ direction))
    for fraction in (0.5, 0.9):
        noise = tracking_measurement_noise(energy, 1e-3, frequency_hz, period_s, fraction)
        predicted_k = steady_state_correction(energy, 1e-3, noise)
        assert tracked_fraction(predicted_k, frequency_hz, period_s) == pytest.approx(fraction, rel=1e-9)
        rls = RecursiveLeastSquares(np.zeros((17, 1)), 100.0 * np.eye(17), RlsConfig(1e-3, noise, 1e9))
        times = np.arange(3000) * period_s
        predictions = []
        for t in times:
            predictions.append(rls.predict(features)[0])
            rls.update(features, np.array([np.sin(2 * np.pi * frequency_hz * t)]))
        tail = times > 30.0
        basis = np.column_stack([np.cos(2 * np.pi * frequency_hz * times[tail]),
                                 np.sin(2 * np.pi * frequency_hz * times[tail])])
        amplitude = np.hypot(*np.linalg.lstsq(basis, np.array(predictions)[tail], rcond=None)[0])
        assert rls.last_correction_fraction == pytest.approx(predicted_k, rel=0.02)
        assert amplitude == pytest.approx(fraction, abs=0.03)


def test_paper_noise_on_our_feature_scale_corrects_four_thousandths_per_update():
    k = steady_state_correction(17.0, 1e-3, 1e3)
    assert k == pytest.approx(0.0041, abs=2e-4)
    assert tracked_fraction(k, 1.0 / 3.0, 0.02) == pytest.approx(0.10, abs=0.01)
