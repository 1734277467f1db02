"""Rows and claims of the paper's Tables 1 and 2 from per-episode test errors over training seeds.

No training or simulation here: ``row_from_seeds`` turns per-seed, per-episode MAE arrays into one
row of ``results/tables.json``; ``build_tables`` assembles the two tables and computes their claims
with ``tools.paper.claims``. A row without data is a ``missing_row``: its numbers are None, never guessed.
"""

from __future__ import annotations

import numpy as np

from tools.paper.claims import claim, over_seeds

ROW_KEYS = ("ours", "paper", "p95", "median", "seeds", "fall_rate")
WORST_SHOWN = 3  # episodes listed per row as the ones that set the max
COMPONENTS = ("wz", "vx", "vy")
REACHED_FRACTION = 0.10  # issue 17: "the max over those it reached within 10 %"
REACHED_FLOOR = 0.1  # |command| below which 10 % of 0.1 (1 cm/s) is the tolerance: a standing command can be reached
REACHED_RULE = (f"|mean velocity after the transient - command| <= {REACHED_FRACTION:.0%} of max(|command|, "
                f"{REACHED_FLOOR:g}) (norm over [wz, vx, vy])")


def _per_seed_figures(episode_mae: np.ndarray) -> dict:
    """Max, 95th percentile and median over test episodes of the per-episode MAE (mean of components)."""
    per_episode = episode_mae.mean(axis=1)
    return {"max": float(per_episode.max()), "p95": float(np.percentile(per_episode, 95)),
            "median": float(np.median(per_episode)), "worst": int(np.argmax(per_episode))}


def row_from_seeds(per_seed: list[dict], test_commands: np.ndarray, test_index: np.ndarray, paper: float,
                   fall_rate: float, reached: np.ndarray | None = None) -> dict:
    """One row: ``ours`` (mean over seeds of the max), p95, median, spread, worst episodes, fall rate.

    ``per_seed`` items hold ``seed`` and ``episode_mae`` (test episodes x 3, rows in the order of
    ``test_commands`` / ``test_index``), plus any training figures to keep (parameters, ...).
    ``reached`` (bool per test episode): the episodes whose robot reached its command (``reached_command``);
    the row then also gives the max over those (``max_reached``), beside the paper's max over all.
    """
    if not per_seed:
        raise ValueError("a row needs at least one training seed")
    shapes = {item["episode_mae"].shape for item in per_seed}
    if shapes != {(len(test_commands), len(COMPONENTS))}:
        raise ValueError(f"per-episode MAE shapes {shapes} do not match {len(test_commands)} test episodes x 3")
    figures = [_per_seed_figures(item["episode_mae"]) for item in per_seed]
    mean_mae = np.mean([item["episode_mae"] for item in per_seed], axis=0)  # (E, 3), mean over seeds
    order = np.argsort(-mean_mae.mean(axis=1))[:WORST_SHOWN]
    worst = [{"test_episode": int(test_index[i]), "command": [float(v) for v in test_commands[i]],
              "mae_mean_over_seeds": float(mean_mae[i].mean()),
              "mae_per_component": dict(zip(COMPONENTS, map(float, mean_mae[i])))} for i in order]
    return {
        "ours": float(np.mean([f["max"] for f in figures])), "paper": paper,
        "p95": float(np.mean([f["p95"] for f in figures])), "median": float(np.mean([f["median"] for f in figures])),
        "seeds": {key: over_seeds([f[key] for f in figures]) for key in ("max", "p95", "median")}
        | {"per_seed": [{"seed": item["seed"], **{k: f[k] for k in ("max", "p95", "median")},
                         "worst_test_episode": int(test_index[f["worst"]]),
                         "worst_command": [float(v) for v in test_commands[f["worst"]]],
                         **{k: v for k, v in item.items() if k not in ("seed", "episode_mae")}}
                        for item, f in zip(per_seed, figures)]},
        "fall_rate": float(fall_rate),
        "worst_episode_command": worst[0]["command"], "worst_episodes": worst,
        "beats_paper": bool(np.mean([f["max"] for f in figures]) <= paper),
        **_reached_figures(per_seed, reached),
    }


def _reached_figures(per_seed: list[dict], reached: np.ndarray | None) -> dict:
    """Max over the test episodes the robot reached within REACHED_FRACTION of its command (mean over seeds)."""
    if reached is None:
        return {}
    if not reached.any():
        return {"max_reached": None, "reached_episodes": 0, "reached_rule": REACHED_RULE}
    maxima = [float(item["episode_mae"].mean(axis=1)[reached].max()) for item in per_seed]
    return {"max_reached": float(np.mean(maxima)), "reached_episodes": int(reached.sum()),
            "reached_rule": REACHED_RULE}


def reached_command(mean_velocity: np.ndarray, commands: np.ndarray) -> np.ndarray:
    """Per episode: the mean velocity after the transient within REACHED_FRACTION of the command (vector norm)."""
    gap = np.linalg.norm(mean_velocity - commands, axis=1)
    return gap <= REACHED_FRACTION * np.maximum(np.linalg.norm(commands, axis=1), REACHED_FLOOR)


def missing_row(paper: float, reason: str) -> dict:
    """A row whose data are not there: every measured figure None, and why."""
    return {"ours": None, "paper": paper, "p95": None, "median": None, "seeds": None, "fall_rate": None,
            "missing": reason}


def _row_claim(table: str, key: str, row: dict) -> dict:
    """Whether one row's max (mean over seeds) is at or below the paper's figure."""
    name = f"{table} row {key}: max test MAE at or below the paper's"
    if row["ours"] is None:
        return claim(name, str(row["paper"]), "missing", False, row["missing"])
    spread = row["seeds"]["max"]
    detail = (f"mean over {spread['n']} seeds, sd {spread['std']:.4f}, range {spread['min']:.4f}-{spread['max']:.4f}"
              f"; p95 {row['p95']:.4f}, median {row['median']:.4f}; worst command {row['worst_episode_command']}")
    if "max_reached" in row:
        reached = "none" if row["max_reached"] is None else f"{row['max_reached']:.4f}"
        detail += f"; max over the {row['reached_episodes']} episodes reached within 10 % of the command: {reached}"
    else:
        detail += "; max over the episodes reached within 10 % of the command: needs rerun (make tables)"
    return claim(name, str(row["paper"]), row["ours"], row["ours"] <= row["paper"], detail)


def _trend_claim(name: str, paper: str, rows: list[dict], holds_if) -> dict:
    """A claim over several rows (None rows make it missing)."""
    if any(row["ours"] is None for row in rows):
        return claim(name, paper, "missing", False, "a row it compares is missing")
    values = [row["ours"] for row in rows]
    return claim(name, paper, " / ".join(f"{value:.4f}" for value in values), bool(holds_if(*values)))


def table_claims(table1: dict, table2: dict) -> list[dict]:
    """Per-row claims against the paper's figures and the two trends the paper states."""
    claims = [_row_claim("Table 1", key, row) for key, row in table1.items()]
    claims += [_row_claim("Table 2", f"H={key}", row) for key, row in table2.items()]
    sizes = [table1[key] for key in ("100", "1000", "12000")]
    claims.append(_trend_claim("Table 1: more training episodes, lower max test MAE (100 > 1,000 > 12,000)",
                               "0.1301 / 0.0429 / 0.0211", sizes, lambda a, b, c: a > b > c))
    histories = [table2[key] for key in ("1", "10", "20")]
    claims.append(_trend_claim("Table 2: H = 10 beats both H = 1 and H = 20", "0.0308 / 0.0211 / 0.0267",
                               histories, lambda a, b, c: b < a and b < c))
    return claims


def build_tables(table1: dict, table2: dict, metadata: dict, fall_regions: dict | None = None) -> dict:
    """The tables.json document: {"table1": {"100", "1000", "12000"}, "table2": {"1", "10", "20"}}, claims."""
    for name, table, keys in (("table1", table1, ("100", "1000", "12000")), ("table2", table2, ("1", "10", "20"))):
        if set(table) != set(keys):
            raise ValueError(f"{name} has rows {sorted(table)}, it needs {list(keys)}")
        for key, row in table.items():
            absent = [field for field in ROW_KEYS if field not in row]
            if absent:
                raise ValueError(f"{name} row {key} lacks {absent}; build rows with row_from_seeds or missing_row")
    document = {"table1": table1, "table2": table2, "claims": table_claims(table1, table2), "metadata": metadata}
    if fall_regions is not None:
        document["fall_regions"] = fall_regions
    return document
