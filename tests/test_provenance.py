"""Provenance on results: a figure's JSON names the commit and the shipped models' hashes; a changed model makes it stale."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from tools.paper import figure3, report, report_provenance
from tools.paper.claims import write_result
from tools.pipeline import provenance

from test_figure3_heldout import synthetic_segments



@pytest.fixture(scope="module")
def figure3_result(tmp_path_factory):
    """Figure 3 on one seed, its robot runs replaced by synthetic intervals, written by the figure's own writer."""
    directory = tmp_path_factory.mktemp("results")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(figure3.fit_dmdc, "collect", lambda mlp, seed, *args: synthetic_segments("dynamics", seed))
        result = figure3.run([0], workers=1, figure_path=directory / "figure3_dmdc.png")
    write_result(result, directory / "figure3.json")
    return directory, json.loads((directory / "figure3.json").read_text())


def test_a_figure_result_names_the_commit_and_the_hashes_of_the_shipped_models(figure3_result):
    _, result = figure3_result
    block = result["provenance"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=provenance.ROOT, capture_output=True, text=True).stdout
    assert block["commit"] == head.strip() and isinstance(block["dirty"], bool)
    shipped = provenance.shipped_models()
    assert block["models"]["adapter/models/mlp_h10.npz"] == shipped["adapter/models/mlp_h10.npz"]
    assert block["models"]["adapter/models/dmdc.npz"] == shipped["adapter/models/dmdc.npz"]
    assert block["seeds"] == [0] and "config/robot.yaml" in block["configs"]
    assert provenance.staleness(block, shipped)[0] == "current"


def test_a_tampered_model_hash_is_reported_stale_and_strict_refuses(figure3_result, tmp_path):
    directory, result = figure3_result
    result["provenance"]["models"]["adapter/models/mlp_h10.npz"] = "0" * 64
    (tmp_path / "figure3.json").write_text(json.dumps(result))
    shutil.copy(directory / "figure3_dmdc.png", tmp_path)
    state, reasons = provenance.staleness(result["provenance"], provenance.shipped_models())
    assert state == "stale" and "mlp_h10.npz" in reasons[0]
    text = report.run(str(tmp_path), None)
    assert "| results/figure3.json | **STALE** |" in text and "**STALE** (models changed since the run)" in text
    with pytest.raises(SystemExit, match="stale or have no provenance"):
        report.run(str(tmp_path), None, strict=True)


def test_a_result_without_provenance_is_named_so_not_refused(tmp_path):
    (tmp_path / "figure3.json").write_text(json.dumps({"seeds": [0], "claims": []}))
    checked = report_provenance.states(report.load_results(tmp_path), provenance.shipped_models())
    assert checked["figure3"] == ("none", [provenance.NO_PROVENANCE])
    assert "no provenance (run before provenance was recorded)" in report.run(str(tmp_path), None)


def test_a_run_from_a_changed_tree_says_so_and_outputs_do_not_count(tmp_path):
    block = provenance.record(seeds=[1], models=[], command=["x"])
    assert block["command"] == "x" and block["models"] == {}
    assert not any(path.startswith(provenance.OUTPUT_FOLDERS) for path in block["dirty_files"])
    assert provenance.staleness({**block, "dirty": True}, {})[1] == ["ran from a tree with uncommitted changes"]


def test_report_is_current_with_the_committed_results(tmp_path):
    """REPORT.md rebuilt from the committed JSON equals the committed REPORT.md (run `make report` if not)."""
    committed = provenance.ROOT / "results"
    for path in committed.iterdir():
        if path.suffix in (".json", ".png"):
            shutil.copy(path, tmp_path)
    report.run(str(tmp_path), None)
    assert (tmp_path / "REPORT.md").read_text() == (committed / "REPORT.md").read_text()


def test_a_datasets_versions_are_those_of_the_imported_modules():
    """The dataset record reads versions from package metadata (no import); they are the modules' own."""
    import platform

    import mujoco
    import numpy as np
    import osqp
    import torch

    from tools.pipeline import datasets

    assert datasets.provenance(kind="test")["versions"] == {
        "python": platform.python_version(), "numpy": np.__version__, "mujoco": mujoco.__version__,
        "osqp": osqp.__version__, "torch": torch.__version__}


def test_an_archived_result_is_listed_with_its_reason_and_passes_strict(figure3_result, tmp_path):
    """results/suite_before.json is the guard before its change, on older models: archived, not stale.
    The same stale hashes under another name are refused by --strict."""
    _, result = figure3_result
    result["provenance"]["models"]["adapter/models/mlp_h10.npz"] = "0" * 64
    (tmp_path / "suite_before.json").write_text(json.dumps({**result, "claims": []}))
    text = report.run(str(tmp_path), None, strict=True)
    assert "| results/suite_before.json | archived |" in text and "f1fea12" in text
    assert "0 of 1 results current, 1 archived." in text
    (tmp_path / "suite_again.json").write_text(json.dumps({**result, "claims": []}))
    with pytest.raises(SystemExit, match="suite_again"):
        report.run(str(tmp_path), None, strict=True)
