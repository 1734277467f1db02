"""The layers hold: robot_sim and adapter never import each other or tools (import-linter's contract)."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
LINT_IMPORTS = shutil.which("lint-imports", path=str(pathlib.Path(sys.executable).parent)) or "lint-imports"
PACKAGES = ("common", "lcm_types", "robot_sim", "adapter", "tools")


def _lint(cwd: pathlib.Path) -> subprocess.CompletedProcess:
    """lint-imports with the project's contract, run in ``cwd``."""
    return subprocess.run([LINT_IMPORTS, "--config", str(REPO / "pyproject.toml")], cwd=cwd, capture_output=True,
                          text=True, timeout=120, env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"})


def test_the_project_keeps_its_layers():
    result = _lint(REPO)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 kept, 0 broken" in result.stdout


def test_an_adapter_module_importing_the_robot_breaks_the_contract(tmp_path):
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "robot_sim" / "plant.py").write_text("X = 1\n")
    (tmp_path / "adapter" / "leak.py").write_text("from robot_sim.plant import X\n")
    result = _lint(tmp_path)
    assert result.returncode != 0
    assert "adapter.leak -> robot_sim.plant" in result.stdout
