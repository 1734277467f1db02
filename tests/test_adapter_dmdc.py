"""Delay embedding and DMDc fit on small known systems; DMDc model files."""

from __future__ import annotations

import numpy as np
import pytest

from adapter.artifact_io import ArtifactFileError, write_artifact
from adapter.delay_embedding import (
    DelayEmbedding,
    delay_block,
    embed_segments,
    embed_sequence,
    snapshot_matrices,
    steady_state_error,
)
from adapter.dmdc import (
    DMDC_FILE_KIND,
    DMDC_FORMAT_VERSION,
    fit_dmdc,
    load_dmdc,
    multi_step_errors,
    one_step_residuals,
    rls_initial_covariance,
    save_dmdc,
)

STATE_DIM = 6
INPUT_DIM = 2


def known_system(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A stable random (A, B) with spectral radius 0.9."""
    rng = np.random.default_rng(seed)
    state_matrix = rng.standard_normal((STATE_DIM, STATE_DIM))
    state_matrix *= 0.9 / np.max(np.abs(np.linalg.eigvals(state_matrix)))
    return state_matrix, rng.standard_normal((STATE_DIM, INPUT_DIM))


def simulate_segments(A, B, num_segments, length, rng, process_noise=0.0):
    """Records (z, du, segment id) of independent runs, each from a fresh random start."""
    states, offsets, ids = [], [], []
    for segment in range(num_segments):
        state = 3.0 * rng.standard_normal(STATE_DIM)
        for _ in range(length):
            offset = rng.standard_normal(INPUT_DIM)
            states.append(state)
            offsets.append(offset)
            ids.append(segment)
            state = A @ state + B @ offset + process_noise * rng.standard_normal(STATE_DIM)
    return np.array(states), np.array(offsets), np.array(ids)


def test_error_is_estimate_minus_measurement():
    assert np.allclose(steady_state_error([1.0, 2.0, 3.0], [0.5, 2.5, 3.0]), [0.5, -0.5, 0.0])


def test_delay_embedding_is_newest_first_and_ready_after_n_pushes():
    embedding = DelayEmbedding(n_delays=3, dim=2)
    for step in range(3):
        assert not embedding.ready
        z = embedding.push(np.array([step, 10.0 + step]))
    assert embedding.ready
    assert np.array_equal(delay_block(z, 0, 2), [2.0, 12.0])
    assert np.array_equal(z, [2.0, 12.0, 1.0, 11.0, 0.0, 10.0])
    z[:] = -1.0  # push returned a copy
    assert embedding.current()[0] == 2.0
    embedding.reset()
    assert not embedding.ready and not embedding.current().any()


def test_embed_sequence_matches_the_streaming_buffer():
    errors = np.random.default_rng(1).standard_normal((12, 3))
    embedding = DelayEmbedding(n_delays=4, dim=3)
    streamed = [embedding.push(error) for error in errors][3:]
    assert np.array_equal(embed_sequence(errors, 4), np.array(streamed))


def test_snapshots_never_pair_samples_across_segments():
    states = np.arange(10.0)[:, None]
    offsets = np.zeros((10, 1))
    segment_id = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 3])
    snapshots = snapshot_matrices(states, offsets, segment_id)
    assert snapshots.num_transitions == 10 - 4  # one transition lost per segment
    assert np.array_equal(snapshots.next_states - snapshots.inputs[:1], np.ones((1, 6)))


def test_embed_segments_drops_the_zero_padded_start_of_each_segment():
    errors = np.arange(14.0).reshape(7, 2)
    offsets = np.arange(7.0)[:, None]
    segment_id = np.array([0, 0, 0, 0, 1, 1, 1])
    z, du, ids = embed_segments(errors, offsets, segment_id, n_delays=3)
    assert np.array_equal(ids, [0, 0, 1])
    assert np.array_equal(du[:, 0], [2.0, 3.0, 6.0])
    assert np.array_equal(z[2], [12.0, 13.0, 10.0, 11.0, 8.0, 9.0])


def test_dmdc_recovers_a_known_system_exactly_from_noise_free_segments():
    A, B = known_system()
    rng = np.random.default_rng(2)
    model = fit_dmdc(snapshot_matrices(*simulate_segments(A, B, num_segments=5, length=20, rng=rng)))
    assert np.max(np.abs(model.A - A)) < 1e-8
    assert np.max(np.abs(model.B - B)) < 1e-8
    assert model.metadata["rank"] == STATE_DIM + INPUT_DIM
    states, offsets, ids = simulate_segments(A, B, num_segments=2, length=3, rng=rng)
    # the last sample of each segment has no successor, so it is not a regressor
    regressors = np.concatenate([states, offsets], axis=1)[[0, 1, 3, 4]]
    assert np.allclose(fit_dmdc(snapshot_matrices(states, offsets, ids)).gram, regressors.T @ regressors)


def test_dmdc_is_close_under_process_noise_and_ridge_shrinks():
    A, B = known_system()
    rng = np.random.default_rng(3)
    snapshots = snapshot_matrices(*simulate_segments(A, B, 10, 400, rng, process_noise=0.05))
    model = fit_dmdc(snapshots)
    assert np.max(np.abs(model.A - A)) < 0.02
    assert np.max(np.abs(model.B - B)) < 0.02
    assert np.sqrt(np.mean(one_step_residuals(model, snapshots) ** 2)) == pytest.approx(0.05, rel=0.1)
    ridged = fit_dmdc(snapshots, ridge=1e5)
    assert np.linalg.norm(ridged.stacked_weights()) < 0.5 * np.linalg.norm(model.stacked_weights())


def test_multi_step_errors_vanish_for_the_true_model_and_respect_segments():
    A, B = known_system()
    rng = np.random.default_rng(4)
    states, offsets, ids = simulate_segments(A, B, num_segments=3, length=8, rng=rng)
    model = fit_dmdc(snapshot_matrices(states, offsets, ids))
    errors = multi_step_errors(model, states, offsets, ids, horizon=5)
    assert errors.shape == (3 * (8 - 5), 5, STATE_DIM)
    assert np.max(np.abs(errors)) < 1e-7


def test_initial_covariance_forms():
    A, B = known_system()
    model = fit_dmdc(snapshot_matrices(*simulate_segments(A, B, 2, 30, np.random.default_rng(5))))
    assert np.allclose(rls_initial_covariance(model, "gram"), model.gram)
    assert np.allclose(rls_initial_covariance(model, "inverse_gram") @ model.gram, np.eye(STATE_DIM + INPUT_DIM))


def test_save_load_round_trip_and_clear_errors(tmp_path):
    A, B = known_system()
    model = fit_dmdc(snapshot_matrices(*simulate_segments(A, B, 2, 30, np.random.default_rng(6))), metadata={"seed": 6})
    path = save_dmdc(tmp_path / "dmdc.npz", model)
    loaded = load_dmdc(path, expected_state_dim=STATE_DIM, expected_input_dim=INPUT_DIM)
    assert np.array_equal(loaded.A, model.A) and np.array_equal(loaded.B, model.B)
    assert loaded.metadata["seed"] == 6
    with pytest.raises(ArtifactFileError, match="state size is 6, this adapter needs 30"):
        load_dmdc(path, expected_state_dim=30)
    bad = write_artifact(
        tmp_path / "bad.npz", DMDC_FILE_KIND, DMDC_FORMAT_VERSION, {"A": A, "B": B, "gram": np.eye(3)}, {}
    )
    with pytest.raises(ArtifactFileError, match=r"bad\.npz: array 'gram' has shape \(3, 3\), expected \(8, 8\).*refit"):
        load_dmdc(bad)
    stale = write_artifact(tmp_path / "stale.npz", DMDC_FILE_KIND, DMDC_FORMAT_VERSION + 1, {}, {})
    with pytest.raises(ArtifactFileError, match="format version"):
        load_dmdc(stale)
    with pytest.raises(ArtifactFileError, match="not found"):
        load_dmdc(tmp_path / "missing.npz")
