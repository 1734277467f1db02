"""The C++ bridge (bridge/) built for the tests, once per version of what it is built from.

The build directory is named by a sha256 over everything the build reads: every file under
``bridge/``, the ``.lcm`` messages it generates its C++ classes from, Debian's LCM headers, and the
versions of cmake, the compiler and lcm-gen. The same inputs give the same build, so a later test
run finds it made (``build/test_bridge/<key>/``, git-ignored) and does not compile it again; any change
to an input is a new key, configured and compiled from scratch in a fresh directory, and the older
builds are removed. ``CHEETAH_FRESH_BRIDGE_BUILD=1`` builds afresh whatever is kept (``.ci/run``
starts from a clean checkout, so it always builds).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import pathlib
import shutil
import subprocess

import pytest

from lcm_process_support import REPO_ROOT

LCM_HEADER_DIRS = (pathlib.Path("/usr/include"), pathlib.Path("/usr/local/include"))
INSTALL_HINT = "sudo apt-get install -y liblcm-dev liblcm-bin g++ cmake (what .ci/run does)"
BUILD_TIMEOUT_S = 600.0
BUILDS = REPO_ROOT / "build" / "test_bridge"
BUILT_MARKER = "built.ok"  # written last: a directory without it is an interrupted build
FRESH_BUILD_VARIABLE = "CHEETAH_FRESH_BRIDGE_BUILD"


def tool(name: str) -> str | None:
    """The path of a program on PATH or in /usr/bin, or None."""
    found = shutil.which(name)
    if found is None and pathlib.Path("/usr/bin", name).exists():
        found = str(pathlib.Path("/usr/bin", name))
    return found


def _compiler() -> str | None:
    return tool("c++") or tool("g++")


def _lcm_header_dir() -> pathlib.Path | None:
    return next((directory / "lcm" for directory in LCM_HEADER_DIRS if (directory / "lcm" / "lcm-cpp.hpp").exists()),
                None)


def missing_toolchain() -> str | None:
    """What is missing to build the bridge, or None."""
    for name in ("cmake", "ctest", "lcm-gen"):
        if tool(name) is None:
            return name
    if _compiler() is None:
        return "a C++ compiler (g++)"
    if _lcm_header_dir() is None:
        return "the LCM C++ header lcm/lcm-cpp.hpp (liblcm-dev)"
    return None


def build_key() -> str:
    """sha256 (first 16 hex digits) over the bridge's sources, the messages, the LCM headers and the tool versions."""
    digest = hashlib.sha256()
    inputs = sorted(path for path in (REPO_ROOT / "bridge").rglob("*") if path.is_file())
    inputs += sorted((REPO_ROOT / "lcm_types").glob("*.lcm")) + sorted(_lcm_header_dir().glob("*"))
    for path in inputs:
        digest.update(f"{path}\0".encode() + path.read_bytes() + b"\0")
    for program in (tool("cmake"), _compiler(), tool("lcm-gen")):
        version = subprocess.run([program, "--version"], capture_output=True, text=True, timeout=30)
        digest.update(f"{program}\0{version.stdout}{version.stderr}\0".encode())
    return digest.hexdigest()[:16]


def _compile(build: pathlib.Path) -> None:
    """cmake configure and build (Release, two jobs) into the empty directory ``build``."""
    cmake = tool("cmake")
    for argv in ([cmake, "-S", str(REPO_ROOT / "bridge"), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                 [cmake, "--build", str(build), "-j", "2"]):
        result = subprocess.run(argv, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
        assert result.returncode == 0, f"{' '.join(argv)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"


def built_bridge() -> pathlib.Path:
    """The build directory of today's bridge, compiled now unless a finished build of the same key is kept."""
    missing = missing_toolchain()
    if missing:
        pytest.skip(f"C++ bridge not built: {missing} is not installed; {INSTALL_HINT}")
    BUILDS.mkdir(parents=True, exist_ok=True)
    key = build_key()
    build = BUILDS / key
    with open(BUILDS / ".lock", "w") as lock:  # another test run in this checkout waits for the build
        fcntl.flock(lock, fcntl.LOCK_EX)
        fresh = os.environ.get(FRESH_BUILD_VARIABLE, "") not in ("", "0")
        if fresh or not (build / BUILT_MARKER).exists():
            shutil.rmtree(build, ignore_errors=True)
            build.mkdir()
            _compile(build)
            (build / BUILT_MARKER).write_text(f"{key}\n")
        for other in BUILDS.iterdir():
            if other.is_dir() and other.name != key:
                shutil.rmtree(other, ignore_errors=True)
    return build
