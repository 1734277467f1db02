"""The training ablation runner on a small synthetic dataset: every variant trains, on the same held-out episodes."""

from __future__ import annotations

import json

import numpy as np

from tools.paper import train_ablation
from tools.pipeline.datasets import DATASET_FORMAT_VERSION, save_dataset

STEPS, HZ = 400, 100.0


def _dataset(path, seed: int, episodes: int) -> str:
    """Constant-command episodes whose velocity follows the command (a steady-state map to learn)."""
    rng = np.random.default_rng(seed)
    commands = rng.normal(0.0, 0.5, (episodes, 3))
    command = np.repeat(commands[:, None, :], STEPS, axis=1)
    phase = np.tile(np.linspace(0.0, 1.0, STEPS)[None, :, None], (episodes, 1, 4))
    velocity = 0.9 * command + rng.normal(0.0, 0.01, command.shape)
    arrays = {"command": command, "contact_phase": phase, "velocity": velocity, "time_s": np.arange(STEPS) / HZ,
              "episode_index": np.arange(episodes), "episode_command": commands}
    save_dataset(path, arrays, {"format_version": DATASET_FORMAT_VERSION, "seed": seed, "episodes_attempted": episodes,
                                "transient_s": 1.0, "created_utc": "synthetic"})
    return str(path)


def test_every_variant_trains_and_is_scored_on_the_same_held_out_episodes(tmp_path):
    data, test = _dataset(tmp_path / "train.npz", 0, 12), _dataset(tmp_path / "test.npz", 1, 4)
    names = ("paper_recipe", "cosine_lr", "longer_training", "batch_128_8x")
    variants = {name: train_ablation.VARIANTS[name] for name in names}
    result = train_ablation.run(data, test, None, seeds=(0,), variants=variants, iterations=40,
                                out=str(tmp_path / "ablation.json"), workers=2)
    assert json.loads((tmp_path / "ablation.json").read_text())["provenance"]["seeds"] == [0]
    rows = result["variants"]
    assert rows["longer_training"]["options"]["iterations"] == train_ablation.LONGER * 40
    assert rows["batch_128_8x"]["options"] == {"batch_size": 128, "evaluation_interval": 2000, "iterations": 320}
    for row in rows.values():
        assert 0 < row["mean"]["heldout_median_episode_mae"] <= row["mean"]["heldout_max_episode_mae"]
        assert row["mean"]["best_validation_loss"] > 0
    assert rows["cosine_lr"]["per_seed"][0]["iterations_run"] == 40
    # a worker process trains what this process trains: the figures do not depend on --workers
    here = train_ablation.train_one(train_ablation.AblationJob("cosine_lr", tuple(sorted(variants["cosine_lr"].items())),
                                                               0, data, test, None, 10, 40))
    there = rows["cosine_lr"]["per_seed"][0]
    assert {k: here[k] for k in train_ablation.FIGURES} == {k: there[k] for k in train_ablation.FIGURES}


def _rows(figures: dict[str, list[tuple[float, float]]]) -> dict:
    """Ablation rows from (validation loss, held-out max) per seed for each variant."""
    rows = {}
    for name, per_seed in figures.items():
        seeds = [{"seed": seed, "best_validation_loss": loss, "heldout_max_episode_mae": worst}
                 for seed, (loss, worst) in enumerate(per_seed)]
        rows[name] = {"per_seed": seeds, "mean": {key: sum(row[key] for row in seeds) / len(seeds)
                                                  for key in ("best_validation_loss", "heldout_max_episode_mae")}}
    return {"variants": rows}


def test_the_claims_follow_the_validation_choice_and_fail_where_it_does_not_help():
    helps = train_ablation.claims(_rows({"paper_recipe": [(0.30, 0.030), (0.31, 0.029)],
                                         "longer": [(0.20, 0.020), (0.21, 0.021)],
                                         "lucky_on_test": [(0.40, 0.010), (0.40, 0.010)]}))
    assert [c["holds"] for c in helps] == [True, True]  # longer is chosen (validation), not lucky_on_test
    assert "chosen: longer" in helps[0]["detail"]
    # the validation choice does not lower the test max in one seed, and its mean is above the paper's
    mixed = train_ablation.claims(_rows({"paper_recipe": [(0.30, 0.030), (0.31, 0.029)],
                                         "longer": [(0.20, 0.025), (0.21, 0.031)]}))
    assert [c["holds"] for c in mixed] == [False, False] and mixed[0]["ours"] == 1.0
    # the paper's recipe itself chosen: nothing was improved
    assert not train_ablation.claims(_rows({"paper_recipe": [(0.10, 0.020)], "other": [(0.20, 0.010)]}))[0]["holds"]


def test_the_table_marks_the_variant_chosen_by_validation_loss(tmp_path, capsys):
    result = _rows({"paper_recipe": [(0.30, 0.030)], "longer": [(0.20, 0.020)]})
    for row in result["variants"].values():
        row["mean"].update(heldout_p95_episode_mae=0.01, heldout_median_episode_mae=0.005)
        row["per_seed"][0]["train_s"] = 60.0
    path = tmp_path / "ablation.json"
    path.write_text(json.dumps(result))
    assert train_ablation.main(["--show", str(path)]) == 0
    shown = capsys.readouterr().out
    assert "| longer (chosen) | 0.0200 |" in shown and "| paper_recipe | 0.0300 |" in shown
