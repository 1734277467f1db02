"""The paper's command distribution (unclipped), fall discarding and counting, and resumable shards."""

import numpy as np
import pytest

from robot_sim.episodes import CommandDistribution
from tools.pipeline import steady_state_episodes as episodes, steady_state_shards as shards
from tools.pipeline.datasets import chain_episodes, load_dataset, merge_shards, shard_chain, shard_directory

DRAWS = 20_000
CLIPPED_DRAWS = 500  # the clipped test compares the first draws of both distributions


def _episode_commands(distribution: str, seed: int = 3, draws: int = DRAWS) -> np.ndarray:
    return np.array([episodes.episode_seeds(seed, i, distribution)[0] for i in range(draws)])


def test_paper_distribution_has_the_papers_moments_and_is_not_clipped():
    draws = _episode_commands("paper")
    mean, variance = np.array([0.0, 0.5, 0.0]), np.array([0.33, 0.5, 0.33])  # paper 3.1: [wz, vx, vy]
    standard_error = np.sqrt(variance / DRAWS)
    assert np.all(np.abs(draws.mean(axis=0) - mean) < 4 * standard_error)
    assert np.allclose(draws.var(axis=0), variance, rtol=0.05)
    limit = np.array(episodes.DISTRIBUTIONS["clipped"].limit)
    beyond = np.mean(np.abs(draws) > limit, axis=0)
    # Gaussian tails beyond the old clip: P(|x| > limit) = 0.082, 0.081, 0.296 for wz, vx, vy.
    assert np.allclose(beyond, [0.082, 0.081, 0.296], atol=0.015)
    assert len(np.unique(draws[:, 2])) == DRAWS  # no value piles up at a bound


def test_clipped_distribution_is_the_clipped_form_of_the_same_draw():
    paper, clipped = _episode_commands("paper", draws=CLIPPED_DRAWS), _episode_commands("clipped", draws=CLIPPED_DRAWS)
    limit = np.array(episodes.DISTRIBUTIONS["clipped"].limit)
    assert np.array_equal(clipped, np.clip(paper, -limit, limit))
    assert np.all(np.abs(clipped) <= limit) and np.any(clipped != paper)
    assert episodes.episode_seeds(3, 7, "paper")[1] == episodes.episode_seeds(3, 7, "clipped")[1]


def test_unknown_distribution_is_refused_with_the_names():
    with pytest.raises(ValueError, match="choose one of"):
        episodes.episode_seeds(0, 0, "uniform")


def test_a_falling_episode_is_discarded_and_recorded(monkeypatch):
    monkeypatch.setitem(episodes.DISTRIBUTIONS, "lateral_2ms",
                        CommandDistribution(mean=(0.0, 0.0, 2.0), variance=(0.0, 0.0, 0.0), limit=None))
    monkeypatch.setitem(episodes.DISTRIBUTIONS, "standing",
                        CommandDistribution(mean=(0.0, 0.0, 0.0), variance=(0.0, 0.0, 0.0), limit=None))
    falling, walking = episodes.run_episode_batch([(None, 0, 0, 2.0, "lateral_2ms"), (None, 0, 1, 2.0, "standing")])
    assert episodes.is_fall(falling) and "roll" in falling["fall_reason"] and 0 < falling["fall_time_s"] < 2.0
    assert not episodes.is_fall(walking) and walking["velocity"].shape == (200, 3)
    stack, record = episodes.stack_results([falling, walking], 10, 0, "standing")
    assert stack["episode_index"].tolist() == [11] and stack["velocity"].shape == (1, 200, 3)
    assert record["fall_episodes"] == [10] and record["fall_reasons"] == [falling["fall_reason"]]


def _synthetic(index: int) -> dict:
    """A fake episode result: every third episode falls; arrays carry the episode index."""
    if index % 3 == 0:
        return {"fall_reason": f"fake fall {index}", "fall_time_s": 0.5}
    return {"time_s": np.arange(4) * 0.01, "command": np.full((4, 3), index, float),
            "contact_phase": np.zeros((4, 4)), "velocity": np.full((4, 3), -index, float)}


def test_shards_are_written_as_they_complete_and_merge_to_the_kept_episodes(tmp_path):
    out = tmp_path / "ss.npz"
    identity = shards.shard_identity(5, None, "paper")
    writer = shards._ShardWriter(shard_directory(out), 0, 10, 4, identity)
    for index in [3, 1, 0, 2, 9, 8, 5, 4, 7]:  # completion order, episode 6 missing: shard 4-8 stays open
        writer(index, _synthetic(index))
    written = sorted(path.name for path in shard_directory(out).glob("*.npz"))
    assert written == ["episodes_000000_000004.npz", "episodes_000008_000010.npz"]
    chain = shard_chain(shard_directory(out), identity)
    assert chain_episodes(chain) == 4  # the gap at 4-8 ends the usable prefix
    writer(6, _synthetic(6))
    chain = shard_chain(shard_directory(out), identity)
    assert chain_episodes(chain) == 10
    arrays, record = merge_shards(chain, 7)
    assert arrays["episode_index"].tolist() == [1, 2, 4, 5]
    assert np.array_equal(arrays["velocity"][:, 0, 0], -arrays["episode_index"])
    assert record["fall_episodes"] == [0, 3, 6] and record["fall_reasons"][1] == "fake fall 3"


def test_a_shard_of_other_settings_is_refused(tmp_path):
    out = tmp_path / "ss.npz"
    writer = shards._ShardWriter(shard_directory(out), 0, 2, 2, shards.shard_identity(5, None, "clipped"))
    writer(0, _synthetic(1))
    writer(1, _synthetic(2))
    with pytest.raises(ValueError, match="other settings"):
        shard_chain(shard_directory(out), shards.shard_identity(5, None, "paper"))


def test_collection_resumes_from_its_shards_and_counts_falls(tmp_path):
    out = str(tmp_path / "ss.npz")
    first = shards.collect_shards(3, 0, out, workers=1, quiet=True, shard_episodes=2, duration_s=0.5)
    again = shards.collect_shards(4, 0, out, workers=1, quiet=True, shard_episodes=2, duration_s=0.5)
    assert (first["episodes_run"], again["episodes_run"]) == (3, 1)
    meta = shards.merge(out, 4, 0, duration_s=0.5)
    data = load_dataset(out)
    assert meta["episodes_attempted"] == 4 and meta["episodes_kept"] + meta["falls"] == 4
    assert meta["fall_rate"] == meta["falls"] / 4 and data.meta["distribution"] == "paper"
    assert np.allclose(data.arrays["attempted_command"], episodes.attempted_commands(0, 4, "paper"))
