"""The benchmark table of docs/performance.md is rendered from the kept bench runs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tools.bench import bench_table


def _bench_dir(tmp_path, runs: list[dict]):
    """A bench directory with kept runs, the last of them as results.json."""
    (tmp_path / "runs").mkdir()
    for index, run in enumerate(runs):
        (tmp_path / "runs" / f"{index:02d}.json").write_text(json.dumps(run))
    (tmp_path / "results.json").write_text(json.dumps(runs[-1]))
    return tmp_path


def test_table_shows_latest_value_and_range(tmp_path):
    old_code = [{"sim_realtime_factor": 4.5}, {"sim_realtime_factor": 5.0}]
    bench = _bench_dir(tmp_path, [*old_code, {"sim_realtime_factor": 17.5}, {"sim_realtime_factor": 19.0},
                                  {"sim_realtime_factor": 21.25}])
    readme = tmp_path / "performance.md"
    readme.write_text("intro\n<!-- bench-table -->\nold table\n<!-- /bench-table -->\nafter\n")
    subprocess.run([sys.executable, "-m", "tools.bench.bench_table", "--doc", str(readme), "--bench-dir", str(bench)],
                   check=True, capture_output=True, timeout=60)
    text = readme.read_text()
    assert "old table" not in text and text.startswith("intro\n") and text.endswith("after\n")
    row = next(line for line in text.splitlines() if "`sim_realtime_factor`" in line)
    assert "| 21.25 | 17.5 – 21.25 | 4.5 – 21.25 | >= 15 |" in row  # latest, the 3 newest runs, all runs
    assert "| n/a | n/a | n/a |" in next(line for line in text.splitlines() if "`lcm_roundtrip_ms_p50`" in line)


def test_missing_markers_say_what_to_add(tmp_path):
    bench = _bench_dir(tmp_path, [{"sim_realtime_factor": 17.5}])
    readme = tmp_path / "README.md"
    readme.write_text("no markers here\n")
    with pytest.raises(SystemExit, match="markers"):
        bench_table.run(str(readme), str(bench))


def test_the_committed_table_is_the_one_the_kept_runs_give():
    doc = bench_table.pathlib.Path(bench_table.TABLE_DOC).read_text()
    latest, runs = bench_table.load_runs()
    committed = doc.split(bench_table.START, 1)[1].split(bench_table.END, 1)[0].strip()
    assert committed == bench_table.render(latest, runs)  # rerun `python -m tools.bench.bench_table` if this fails
