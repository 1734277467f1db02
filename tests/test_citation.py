"""CITATION.cff is valid CFF 1.2.0 (cffconvert's schema check) and agrees with LICENSE and pyproject.toml."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import tomllib

import pytest
import yaml

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
CITATION = REPO_ROOT / "CITATION.cff"
CFFCONVERT = pathlib.Path(sys.executable).with_name("cffconvert")
VALIDATE_TIMEOUT_S = 60


def validate(path: pathlib.Path) -> subprocess.CompletedProcess:
    """cffconvert's validation of one file."""
    if not CFFCONVERT.exists():
        pytest.fail(f"{CFFCONVERT} not found: install the dev extra (pip install -e '.[dev]')")
    return subprocess.run([str(CFFCONVERT), "--validate", "-i", str(path)], capture_output=True, text=True,
                          timeout=VALIDATE_TIMEOUT_S)


def test_citation_file_is_valid_cff():
    done = validate(CITATION)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "valid" in done.stdout


@pytest.mark.parametrize("breakage", ["no paper authors", "bad version", "unknown key"])
def test_a_broken_citation_file_fails_validation(tmp_path, breakage):
    data = yaml.safe_load(CITATION.read_text())
    if breakage == "no paper authors":
        del data["preferred-citation"]["authors"]
    elif breakage == "bad version":
        data["cff-version"] = "9.9.9"
    else:
        data["publisher-of-the-year"] = "x"
    broken = tmp_path / "CITATION.cff"
    broken.write_text(yaml.safe_dump(data, allow_unicode=True, sort_keys=False))
    assert validate(broken).returncode != 0


def test_citation_names_the_license_and_version_the_project_ships():
    data = yaml.safe_load(CITATION.read_text())
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    assert data["license"] == "MIT" and (REPO_ROOT / "LICENSE").read_text().startswith("MIT License")
    assert data["version"] == project["version"]
    assert data["preferred-citation"]["title"].startswith("A Learning-based Framework to Adapt Legged Robots")
