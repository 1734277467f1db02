"""Generate the C++ bridge's safety limits from config/safety.yaml: one source for both robot sides.

    python -m tools.operate.gen_bridge_limits [--check]

Writes ``bridge/include/cheetah_bridge/safety_limits.hpp`` (committed, so a robot builds the bridge
without Python): one ``constexpr`` per key of ``config/safety.yaml``, read through the Python
``SafetyConfig`` (unknown keys refused, defaults filled in), named as the key and printed so that
the C++ compiler reads back the same double. ``SafetyConfig`` in ``bridge/.../safety.hpp`` and the
mux's ``max_delta_u`` take their defaults from it. ``--check`` exits 1 when the committed header is
stale; tests/test_bridge.py also builds the bridge and compares its compiled limits with the YAML.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

from common.typed_config import load_yaml
from robot_sim.safety import SafetyConfig

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
SAFETY_YAML = REPO_ROOT / "config" / "safety.yaml"
HEADER = REPO_ROOT / "bridge" / "include" / "cheetah_bridge" / "safety_limits.hpp"
NAMESPACE = "cheetah_bridge::safety_yaml"


def _literal(value: object) -> tuple[str, str]:
    """(C++ type, literal) of a YAML value: bool, double or a 3-array of doubles."""
    if isinstance(value, bool):
        return "bool", "true" if value else "false"
    if isinstance(value, (int, float)):
        return "double", repr(float(value))
    if isinstance(value, tuple) and all(isinstance(item, (int, float)) for item in value):
        return f"std::array<double, {len(value)}>", "{" + ", ".join(repr(float(item)) for item in value) + "}"
    raise TypeError(f"no C++ form for {value!r}")


def header_text(config: SafetyConfig, source: str = "config/safety.yaml") -> str:
    """The header for ``config``."""
    lines = [f"// Generated from {source} by python -m tools.operate.gen_bridge_limits: do not edit.",
             "// tests/test_bridge.py regenerates it and checks the compiled bridge's limits against the YAML.",
             "#pragma once", "", "#include <array>", "", f"namespace {NAMESPACE} {{", ""]
    for field in dataclasses.fields(config):
        kind, literal = _literal(getattr(config, field.name))
        lines.append(f"inline constexpr {kind} {field.name} = {literal};")
    return "\n".join(lines + ["", f"}}  // namespace {NAMESPACE}", ""])


def run(*, check: bool = False) -> int:
    """Write (or with ``check`` compare) the header; 0 when it is up to date afterwards."""
    text = header_text(load_yaml(SafetyConfig, SAFETY_YAML))
    if check:
        current = HEADER.read_text() if HEADER.is_file() else ""
        if current != text:
            print(f"{HEADER.relative_to(REPO_ROOT)} is stale: run python -m tools.operate.gen_bridge_limits")
            return 1
        return 0
    HEADER.write_text(text)
    print(f"wrote {HEADER.relative_to(REPO_ROOT)} from {SAFETY_YAML.relative_to(REPO_ROOT)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and generate."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only say whether the committed header is stale")
    return run(check=parser.parse_args(argv).check)


if __name__ == "__main__":
    sys.exit(main())
