"""The layers hold (import-linter's contracts): robot_sim and adapter never import each other or tools, and inside
tools the benchmarks sit on top, the paper's experiments beside the fault tools, operating below, the pipeline at the ground."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
LINT_IMPORTS = shutil.which("lint-imports", path=str(pathlib.Path(sys.executable).parent)) or "lint-imports"
PACKAGES = ("common", "lcm_types", "robot_sim", "adapter", "tools")
TOOLS_PACKAGES = ("bench", "paper", "faults", "operate", "pipeline")


def _lint(cwd: pathlib.Path) -> subprocess.CompletedProcess:
    """lint-imports with the project's contract, run in ``cwd``."""
    return subprocess.run([LINT_IMPORTS, "--config", str(REPO / "pyproject.toml")], cwd=cwd, capture_output=True,
                          text=True, timeout=120, env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"})


def test_the_project_keeps_its_layers():
    result = _lint(REPO)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


def _empty_project(root: pathlib.Path) -> None:
    """The project's packages, empty."""
    for package in PACKAGES + tuple(f"tools/{name}" for name in TOOLS_PACKAGES):
        (root / package).mkdir(parents=True)
        (root / package / "__init__.py").write_text("")


def test_an_adapter_module_importing_the_robot_breaks_the_contract(tmp_path):
    _empty_project(tmp_path)
    (tmp_path / "robot_sim" / "plant.py").write_text("X = 1\n")
    (tmp_path / "adapter" / "leak.py").write_text("from robot_sim.plant import X\n")
    result = _lint(tmp_path)
    assert result.returncode != 0
    assert "adapter.leak -> robot_sim.plant" in result.stdout


def test_the_pipeline_importing_a_figure_breaks_the_tools_contract(tmp_path):
    _empty_project(tmp_path)
    (tmp_path / "tools" / "paper" / "figure6.py").write_text("PAPER_FORMS = {}\n")
    (tmp_path / "tools" / "pipeline" / "closed_loop.py").write_text("from tools.paper.figure6 import PAPER_FORMS\n")
    result = _lint(tmp_path)
    assert result.returncode != 0
    assert "tools.pipeline.closed_loop -> tools.paper.figure6" in result.stdout


def test_the_fault_tools_importing_a_figure_breaks_the_tools_contract(tmp_path):
    _empty_project(tmp_path)
    (tmp_path / "tools" / "paper" / "impulse_wire.py").write_text("X = 1\n")
    (tmp_path / "tools" / "faults" / "link_sweep.py").write_text("from tools.paper.impulse_wire import X\n")
    result = _lint(tmp_path)
    assert result.returncode != 0
    assert "tools.faults.link_sweep -> tools.paper.impulse_wire" in result.stdout
