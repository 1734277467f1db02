"""Tables 1 and 2: the row and document builder, its claims, lazy training windows, fall regions."""

import numpy as np
import pytest
import torch

from adapter.mlp_windows import episode_windows
from adapter.steady_state_mlp import MlpConfig
from adapter.train_mlp import LazyWindows, TrainConfig, column_moments, train_steady_state_mlp
from tools.pipeline.fall_regions import fall_regions
from tools.paper.table_rows import ROW_KEYS, build_tables, missing_row, row_from_seeds

COMMANDS = np.array([[0.0, 0.5, 0.0], [1.0, -1.3, -0.6], [0.2, 1.0, 0.1], [0.0, 0.0, 0.3]])


def _seed(seed: int, worst_scale: float) -> dict:
    """Per-episode MAE of 4 test episodes; episode 1 is the worst by ``worst_scale``."""
    mae = np.full((4, 3), 0.01 * (seed + 1))
    mae[1] *= worst_scale
    return {"seed": seed, "episode_mae": mae, "parameters": 3587}


def test_row_reports_max_p95_median_spread_and_the_worst_command():
    row = row_from_seeds([_seed(0, 10.0), _seed(1, 10.0)], COMMANDS, np.array([3, 5, 8, 9]), 0.0429, 0.25)
    assert row["ours"] == pytest.approx(np.mean([0.1, 0.2]))  # max per seed, mean over seeds
    assert row["median"] == pytest.approx(np.mean([0.01, 0.02]))
    assert row["p95"] == pytest.approx(np.mean([np.percentile([0.01, 0.1, 0.01, 0.01], 95),
                                                np.percentile([0.02, 0.2, 0.02, 0.02], 95)]))
    assert row["seeds"]["max"]["n"] == 2 and row["seeds"]["max"]["std"] == pytest.approx(np.std([0.1, 0.2], ddof=1))
    assert row["worst_episode_command"] == COMMANDS[1].tolist() and row["worst_episodes"][0]["test_episode"] == 5
    assert row["seeds"]["per_seed"][1]["worst_command"] == COMMANDS[1].tolist()
    assert row["fall_rate"] == 0.25 and row["beats_paper"] is False


def test_row_refuses_errors_of_another_test_set():
    with pytest.raises(ValueError, match="do not match"):
        row_from_seeds([_seed(0, 1.0)], COMMANDS[:3], np.arange(3), 0.1, 0.0)


def _tables(large: dict) -> dict:
    good = row_from_seeds([_seed(0, 1.0), _seed(1, 1.0)], COMMANDS, np.arange(4), 0.1301, 0.1)
    worse = row_from_seeds([_seed(2, 3.0)], COMMANDS, np.arange(4), 0.0429, 0.1)
    table1 = {"100": worse, "1000": good, "12000": large}
    table2 = {"1": large, "10": large, "20": large}
    return build_tables(table1, table2, {"distribution": "paper"})


def test_document_has_the_tables_shape_and_missing_rows_make_claims_that_do_not_hold():
    document = _tables(missing_row(0.0211, "300 of 12000 training episodes collected"))
    assert set(document["table1"]) == {"100", "1000", "12000"} and set(document["table2"]) == {"1", "10", "20"}
    for table in ("table1", "table2"):
        for row in document[table].values():
            assert set(ROW_KEYS) <= set(row)
    claims = {c["name"]: c for c in document["claims"]}
    assert claims["Table 1 row 100: max test MAE at or below the paper's"]["holds"] is False  # 0.09 > ... no
    assert claims["Table 1 row 100: max test MAE at or below the paper's"]["ours"] == pytest.approx(0.09)
    assert claims["Table 1 row 1000: max test MAE at or below the paper's"]["ours"] == pytest.approx(0.015)
    missing = claims["Table 1 row 12000: max test MAE at or below the paper's"]
    assert missing["ours"] == "missing" and missing["holds"] is False and "300 of 12000" in missing["detail"]
    assert all(c["holds"] is False for c in document["claims"] if "trend" in c["name"] or "H = 10" in c["name"])


def test_trend_claim_is_computed_from_the_rows():
    large = row_from_seeds([_seed(0, 0.5)], COMMANDS, np.arange(4), 0.0211, 0.1)
    claims = {c["name"]: c for c in _tables(large)["claims"]}
    trend = claims["Table 1: more training episodes, lower max test MAE (100 > 1,000 > 12,000)"]
    assert trend["holds"] is True and trend["ours"] == "0.0900 / 0.0150 / 0.0100"
    assert claims["Table 2: H = 10 beats both H = 1 and H = 20"]["holds"] is False  # all three rows equal


def test_document_refuses_a_table_without_its_rows():
    row = missing_row(0.1, "none")
    with pytest.raises(ValueError, match="needs"):
        build_tables({"100": row, "1000": row}, {"1": row, "10": row, "20": row}, {})


def _episodes(rng, episodes=5, samples=40):
    command = rng.normal(size=(episodes, samples, 3)).astype(np.float32)
    contact = rng.uniform(size=(episodes, samples, 4)).astype(np.float32)
    velocity = rng.normal(size=(episodes, samples, 3)).astype(np.float32)
    return command, contact, velocity, np.arange(samples) * 0.01


def test_lazy_windows_equal_the_materialised_windows():
    command, contact, velocity, time_s = _episodes(np.random.default_rng(0))
    observations, _, _ = episode_windows(command, contact, velocity, time_s, 4, 0.2)
    lazy = LazyWindows(command, contact, 20, 4)
    rows = np.array([0, 7, 19, 20, 99, len(observations) - 1])
    assert lazy.shape == observations.shape
    np.testing.assert_array_equal(lazy[rows], observations[rows])
    mean, scale = column_moments(lazy, np.arange(len(lazy)), chunk=13)
    np.testing.assert_allclose(mean, observations.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(scale, observations.std(axis=0), atol=1e-6)


def test_training_on_lazy_windows_gives_the_same_model_as_on_arrays():
    command, contact, velocity, time_s = _episodes(np.random.default_rng(1), episodes=6)
    observations, targets, episode_id = episode_windows(command, contact, velocity, time_s, 2, 0.1)
    config, train = MlpConfig(history_steps=2), TrainConfig(iterations=40, evaluation_interval=20, seed=3)
    eager = train_steady_state_mlp(observations, targets, episode_id, config, train)
    lazy = train_steady_state_mlp(LazyWindows(command, contact, 10, 2), targets, episode_id, config, train)
    for name, value in eager.model.state_dict().items():
        torch.testing.assert_close(lazy.model.state_dict()[name], value, atol=1e-5, rtol=1e-4)


def test_fall_regions_count_falls_per_bin_and_against_the_clip_box():
    commands = np.array([[0.0, 0.5, 0.0], [0.0, 0.5, 1.5], [1.8, 0.5, 0.0], [0.0, 2.5, 0.0]])
    regions = fall_regions(commands, np.array([False, True, True, False]))
    assert regions["fall_rate"] == 0.5 and regions["inside_clip_box"] == {"attempted": 1, "fall_rate": 0.0}
    assert regions["outside_clip_box"]["fall_rate"] == pytest.approx(2 / 3)
    vy = {b["low"]: b for b in regions["bins"]["abs_vy_mps"]}
    assert (vy[1.2]["attempted"], vy[1.2]["falls"]) == (1, 1) and vy[0.0]["fall_rate"] == pytest.approx(1 / 3)
    assert sum(b["attempted"] for b in regions["bins"]["vx_mps"]) == 4
    assert {b["low"]: b for b in regions["bins"]["abs_wz_rps"]}[0.5]["fall_rate"] is None


def test_quick_preparation_uses_the_shard_prefix_on_disk_and_never_collects(tmp_path, monkeypatch):
    from tools.pipeline import collect_steady_state, steady_state_shards as shards
    from tools.paper import paper_tables
    from tools.pipeline.datasets import load_dataset, shard_directory

    path = str(tmp_path / "train.npz")
    writer = shards._ShardWriter(shard_directory(path), 0, 10, 4, shards.shard_identity(0, None, "paper"))
    for index in range(10):
        writer(index, {"fall_reason": "fake", "fall_time_s": 0.1} if index == 2 else
               {"time_s": np.arange(3) * 0.01, "command": np.zeros((3, 3)), "contact_phase": np.zeros((3, 4)),
                "velocity": np.zeros((3, 3))})
    for module in (shards, collect_steady_state):  # the two that call collect (shards, and --grow)
        monkeypatch.setattr(module, "collect", lambda *args, **kwargs: pytest.fail("quick mode collected"))
    assert paper_tables.prepare(path, 8, 0, "paper", collect=False) == 8
    assert load_dataset(path).meta["episodes_attempted"] == 8 and paper_tables.fall_rate(path, 8) == 1 / 8
    assert paper_tables.prepare(path, 100, 0, "paper", collect=False) == 10
    with pytest.raises(ValueError, match="other settings"):  # a file's shards belong to one distribution
        paper_tables.prepare(path, 100, 0, "clipped", collect=False)


def _synthetic_shards(path: str, seed: int, episodes: int) -> None:
    from tools.pipeline import steady_state_shards as shards
    from tools.pipeline.datasets import shard_directory

    rng = np.random.default_rng(seed)
    writer = shards._ShardWriter(shard_directory(path), 0, episodes, 4, shards.shard_identity(seed, None, "paper"))
    for index in range(episodes):
        writer(index, {"time_s": np.arange(300) * 0.01, "command": rng.normal(size=(300, 3)),
                       "contact_phase": rng.uniform(size=(300, 4)), "velocity": rng.normal(size=(300, 3))})


def test_tool_runs_quick_and_marks_the_rows_it_has_no_data_for(tmp_path):
    import json
    import os
    import subprocess
    import sys

    train, test, out = str(tmp_path / "train.npz"), str(tmp_path / "test.npz"), tmp_path / "tables.json"
    _synthetic_shards(train, 0, 6)
    _synthetic_shards(test, 1, 5)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    result = subprocess.run([sys.executable, "-m", "tools.paper.paper_tables", "--quick", "--data", train, "--test-data",
                             test, "--test-episodes", "5", "--out", str(out)], cwd=root, capture_output=True,
                            text=True, timeout=300, env=dict(os.environ, PYTHONPATH=root, OMP_NUM_THREADS="1"))
    assert result.returncode == 0, result.stderr[-2000:]
    document = json.loads(out.read_text())
    assert document["table1"]["100"]["missing"].startswith("6 of 100 training episodes")
    assert all(claim["holds"] is False for claim in document["claims"])
    assert document["metadata"]["test_episodes"] == 5 and (tmp_path / "tables_falls.png").is_file()


def test_row_gives_the_max_over_episodes_reached_within_10_percent_beside_the_max_over_all():
    from tools.paper.table_rows import reached_command

    mean_velocity = COMMANDS.copy()
    mean_velocity[1] = [0.5, -0.8, -0.3]  # the fast diagonal command the robot does not reach
    reached = reached_command(mean_velocity, COMMANDS)
    assert reached.tolist() == [True, False, True, True]
    row = row_from_seeds([_seed(0, 10.0), _seed(1, 10.0)], COMMANDS, np.array([3, 5, 8, 9]), 0.0429, 0.0, reached)
    assert row["ours"] == pytest.approx(np.mean([0.1, 0.2]))  # the headline stays the paper's metric
    assert row["max_reached"] == pytest.approx(np.mean([0.01, 0.02])) and row["reached_episodes"] == 3
    assert reached_command(np.array([[0.0, 0.005, 0.0]]), np.zeros((1, 3))).tolist() == [True]  # standing: 1 cm/s


def _synthetic_rows(rng, episodes: int = 12, steps: int = 40):
    """Observations whose last command column sets the target, split into episodes."""
    inputs = rng.normal(size=(episodes * steps, MlpConfig(history_steps=1).input_dim)).astype(np.float32)
    targets = np.column_stack([inputs[:, 0], 2 * inputs[:, 1], -inputs[:, 2]]).astype(np.float64)
    return inputs, targets, np.repeat(np.arange(episodes), steps)


def test_training_options_default_to_the_paper_recipe_and_change_what_they_name():
    assert TrainConfig() == TrainConfig(normalise_inputs=True, lr_schedule="plateau", early_stopping_patience=None)
    with pytest.raises(ValueError, match="unknown lr_schedule"):
        TrainConfig(lr_schedule="warm")
    inputs, targets, ids = _synthetic_rows(np.random.default_rng(0))
    inputs[:, 0] *= 50.0  # a column on another scale
    config = MlpConfig(history_steps=1)
    raw = train_steady_state_mlp(inputs, targets, ids, config, TrainConfig(iterations=60, evaluation_interval=10,
                                                                           normalise_inputs=False))
    assert torch.all(raw.model.input_scale == 1.0) and torch.all(raw.model.input_mean == 0.0)
    early = train_steady_state_mlp(inputs, targets, ids, config, TrainConfig(iterations=5000, evaluation_interval=10,
                                                                             early_stopping_patience=2,
                                                                             learning_rate=1.0))
    assert early.validation_history[-1][0] < 5000  # a diverging rate stops early instead of running on
    cosine = train_steady_state_mlp(inputs, targets, ids, config, TrainConfig(iterations=60, evaluation_interval=10,
                                                                              lr_schedule="cosine"))
    assert cosine.validation_history[-1][2] < 1e-4  # annealed to about the floor at the last iteration
