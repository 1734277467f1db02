"""The manual holds together: README within its length, its quick start first, and every link, named module,
path and command option in README, docs/ and bench/HISTORY.md real."""

from __future__ import annotations

import ast
import contextlib
import functools
import importlib
import importlib.util
import io
import pathlib
import re

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
README = REPO_ROOT / "README.md"
README_MAX_LINES = 300
QUICK_START_LINES = 40  # the two first commands must be on the first screen
PAGES = sorted([README, *REPO_ROOT.glob("docs/**/*.md"), REPO_ROOT / "bench" / "HISTORY.md"])
OTHER_REPOSITORY_PATHS = {REPO_ROOT / "docs" / "real_robot.md"}  # names Cheetah-Software's own files
PACKAGES = ("tools", "adapter", "robot_sim", "common", "lcm_types")
FILE_SUFFIXES = ("md", "py", "yaml", "json", "png", "npz", "lcm", "cff", "txt", "mp4")  # `adapter.md` is a file
LINK = re.compile(r"\]\(([^)\s]+)\)")
DOTTED = re.compile(r"(?<![\w./])((?:%s)(?:\.[A-Za-z_]\w*)+)" % "|".join(PACKAGES))
PATH = re.compile(r"(?<![\w./])((?:%s|config|tests|bridge|results|bench|docs)/[\w./-]*\w)" % "|".join(PACKAGES))


OUTPUTS = ("results/",)  # what a run writes may be named before it has run (linked files are checked as links)


def _exists(path: str) -> bool:
    """A path of the repository, or the stem of one (``results/soak`` for .json and .png, a binary's source)."""
    return path.startswith(OUTPUTS) or (REPO_ROOT / path).exists() or any(REPO_ROOT.glob(f"{path}.*"))


def slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def anchors(page: pathlib.Path) -> set[str]:
    """The anchors of a page's headings."""
    return {slug(line.lstrip("#")) for line in page.read_text().splitlines() if line.startswith("#")}


def top_level_names(path: pathlib.Path) -> set[str]:
    """Names a module defines or imports at its top level (classes, functions, assignments, imports)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {target.id for target in node.targets if isinstance(target, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(alias.asname or alias.name).split(".")[0] for alias in node.names}
    return names


def _module_spec(name: str):
    """The import spec of a module, or None (also when a parent is a plain module, not a package)."""
    try:
        return importlib.util.find_spec(name)
    except (ModuleNotFoundError, AttributeError):
        return None


def unresolved(dotted: str) -> str | None:
    """Why a dotted name in the docs names no module (or no top-level name of one); None when it does."""
    parts = dotted.split(".")
    found = None
    for cut in range(2, len(parts) + 1):
        spec = _module_spec(".".join(parts[:cut]))
        if spec is None or spec.origin is None:
            break
        found = (cut, spec)
    if found is None:
        return "no such module"
    cut, spec = found
    rest = parts[cut:]
    if not rest or rest[0] in top_level_names(pathlib.Path(spec.origin)):
        return None
    return f"{'.'.join(parts[:cut])} has no top-level {rest[0]}"


def test_readme_is_a_manual_of_at_most_300_lines_with_the_two_commands_first():
    lines = README.read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; move detail to docs/"
    first = "\n".join(lines[:QUICK_START_LINES])
    assert "make demo" in first and "make test" in first


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO_ROOT)))
def test_every_relative_link_and_anchor_exists(page):
    broken = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        file_part, _, anchor = target.partition("#")
        linked = (page.parent / file_part).resolve() if file_part else page
        if not linked.exists():
            broken.append(target)
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(target)
    assert not broken, f"{page.name}: broken links {broken}"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO_ROOT)))
def test_every_named_module_and_path_exists(page):
    text = page.read_text()
    paths = set() if page in OTHER_REPOSITORY_PATHS else set(PATH.findall(text))
    names = {name for name in DOTTED.findall(text) if name.rsplit(".", 1)[1] not in FILE_SUFFIXES}
    bad = {name: why for name in names if (why := unresolved(name))}
    missing = sorted(path for path in paths if not _exists(path))
    assert not bad and not missing, f"{page.name}: stale names {bad}, missing paths {missing}"


COMMAND = re.compile(r"python -m ((?:%s)(?:\.\w+)+)([^`|;#&\n]*)" % "|".join(PACKAGES))
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")


@functools.cache
def known_options(module: str) -> frozenset[str]:
    """The options a command-line tool takes, read from its own ``--help`` (its ``main`` run in process)."""
    output = io.StringIO()
    with contextlib.redirect_stdout(output), pytest.raises(SystemExit):
        importlib.import_module(module).main(["--help"])
    return frozenset(OPTION.findall(output.getvalue()))


def documented_commands(text: str) -> list[tuple[str, set[str]]]:
    """(module, options) of every `python -m` command of the project in a page, continuation lines joined."""
    joined = re.sub(r"\\\n\s*", " ", text)
    return [(module, set(OPTION.findall(rest))) for module, rest in COMMAND.findall(joined)]


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO_ROOT)))
def test_every_documented_option_is_one_the_tool_takes(page):
    wrong = {}
    for module, options in documented_commands(page.read_text()):
        missing = sorted(options - {"--help"} - known_options(module)) if options else []
        if missing:
            wrong.setdefault(module, set()).update(missing)
    assert not wrong, f"{page.name}: options the tools do not take: {wrong}"


def test_the_checks_catch_a_stale_module_a_missing_name_and_a_broken_anchor(tmp_path):
    assert unresolved("tools.bench_cmpc") == "no such module"  # the path before tools/ became packages
    assert unresolved("tools.paper.report.no_such_function") == "tools.paper.report has no top-level no_such_function"
    assert unresolved("tools.paper.report.render_summary") is None
    assert "quick-start" in anchors(README) and "no-such-heading" not in anchors(README)
    commands = documented_commands("`python -m tools.paper.experiments all --chunk-size 4`")
    assert commands == [("tools.paper.experiments", {"--chunk-size"})]
    assert "--chunk-size" not in known_options("tools.paper.experiments")  # a documented error of issue 19
    assert "--chunk-size" in known_options("tools.pipeline.walk_check")
    assert "--ordinary-scheduling" not in known_options("tools.paper.impulse_wire")
    assert "--ordinary-scheduling" in known_options("tools.paper.figure6")
