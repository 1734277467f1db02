"""Regenerate the LCM message bindings: committed Python under lcm_types/, Java into build/.

Python goes to ``lcm_types/cheetah_lcm/`` (committed, checked by ``tests/test_lcm_types.py``).
Java is generated into ``build/java/src``, compiled against the ``lcm.jar`` shipped in the lcm
wheel and packed into ``build/cheetah_lcm.jar`` (not committed), which the Java ``lcm-spy``
needs on its CLASSPATH to decode the project's messages.
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile

import lcm

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
LCM_SOURCE_DIR = REPO_ROOT / "lcm_types"
LCM_PACKAGE = "cheetah_lcm"
PYTHON_PACKAGE_DIR = LCM_SOURCE_DIR / LCM_PACKAGE
DEFAULT_JAR_PATH = REPO_ROOT / "build" / f"{LCM_PACKAGE}.jar"
LCM_WHEEL_ROOT = pathlib.Path(lcm.__file__).resolve().parent.parent


class GenerationError(RuntimeError):
    """lcm-gen, javac or jar failed or could not be found."""


def lcm_sources() -> list[pathlib.Path]:
    """The project's ``.lcm`` files, sorted so that generation is reproducible."""
    return sorted(LCM_SOURCE_DIR.glob("*.lcm"))


def lcm_gen_executable() -> pathlib.Path:
    """The ``lcm-gen`` binary of the lcm wheel this interpreter uses."""
    candidate = LCM_WHEEL_ROOT / "bin" / "lcm-gen"
    if candidate.is_file():
        return candidate
    found = shutil.which("lcm-gen")
    if found is None:
        raise GenerationError("lcm-gen not found: install the 'lcm' Python wheel")
    return pathlib.Path(found)


def lcm_jar_path() -> pathlib.Path:
    """The ``lcm.jar`` shipped in the lcm wheel."""
    jar = LCM_WHEEL_ROOT / "share" / "java" / "lcm.jar"
    if not jar.is_file():
        raise GenerationError(f"lcm.jar not found at {jar}")
    return jar


def java_tool(name: str) -> str:
    """Path of a JDK tool (``javac``, ``jar``), or GenerationError naming it."""
    found = shutil.which(name)
    if found is None:
        raise GenerationError(f"'{name}' not found on PATH: install a JDK (for example openjdk-17-jdk)")
    return found


def _run(command: list[str]) -> None:
    """Run a generator command; raise GenerationError with its output on failure."""
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise GenerationError(f"{' '.join(command)} failed:\n{result.stdout}{result.stderr}")


def generate_python(out_dir: pathlib.Path) -> pathlib.Path:
    """Generate the Python bindings under ``out_dir``; return the package directory."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sources = [str(path) for path in lcm_sources()]
    _run([str(lcm_gen_executable()), "--python", "--ppath", str(out_dir), *sources])
    return out_dir / LCM_PACKAGE


def update_committed_python() -> list[str]:
    """Regenerate ``lcm_types/cheetah_lcm`` from scratch; return the file names written."""
    with tempfile.TemporaryDirectory() as scratch:
        fresh = generate_python(pathlib.Path(scratch))
        PYTHON_PACKAGE_DIR.mkdir(exist_ok=True)
        for stale in PYTHON_PACKAGE_DIR.glob("*.py"):
            stale.unlink()
        names = sorted(path.name for path in fresh.glob("*.py"))
        for name in names:
            shutil.copyfile(fresh / name, PYTHON_PACKAGE_DIR / name)
    return names


def build_jar(jar_path: pathlib.Path = DEFAULT_JAR_PATH, work_dir: pathlib.Path | None = None) -> pathlib.Path:
    """Generate Java, compile it against lcm.jar and pack ``jar_path``; return ``jar_path``."""
    work_dir = work_dir or jar_path.parent / "java"
    source_dir, class_dir = work_dir / "src", work_dir / "classes"
    for directory in (source_dir, class_dir):
        shutil.rmtree(directory, ignore_errors=True)
        directory.mkdir(parents=True)
    sources = [str(path) for path in lcm_sources()]
    _run([str(lcm_gen_executable()), "--java", "--jpath", str(source_dir), *sources])
    java_files = sorted(str(path) for path in source_dir.rglob("*.java"))
    _run([java_tool("javac"), "-nowarn", "-cp", str(lcm_jar_path()), "-d", str(class_dir), *java_files])
    jar_path.parent.mkdir(parents=True, exist_ok=True)
    _run([java_tool("jar"), "cf", str(jar_path), "-C", str(class_dir), "."])
    return jar_path


def jar_is_stale(jar_path: pathlib.Path = DEFAULT_JAR_PATH) -> bool:
    """True when ``jar_path`` is missing or older than any ``.lcm`` source."""
    if not jar_path.is_file():
        return True
    built = jar_path.stat().st_mtime
    return any(source.stat().st_mtime > built for source in lcm_sources())


def run(*, python: bool = True, java: bool = True, jar_path: pathlib.Path = DEFAULT_JAR_PATH) -> int:
    """Regenerate the requested bindings and report what was written."""
    if python:
        names = update_committed_python()
        print(f"python: {len(names)} files in {PYTHON_PACKAGE_DIR.relative_to(REPO_ROOT)}/")
    if java:
        print(f"java: {build_jar(jar_path)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and regenerate the LCM bindings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-python", action="store_true", help="skip the committed Python bindings")
    parser.add_argument("--no-java", action="store_true", help="skip the Java jar for lcm-spy")
    parser.add_argument("--jar", type=pathlib.Path, default=DEFAULT_JAR_PATH, help="output jar path")
    args = parser.parse_args(argv)
    try:
        return run(python=not args.no_python, java=not args.no_java, jar_path=args.jar)
    except GenerationError as error:
        print(f"gen_lcm_types: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
