"""Open the Java lcm-spy GUI with the project's message types on its CLASSPATH.

Builds ``build/cheetah_lcm.jar`` first when it is missing or older than an ``.lcm`` file, then
runs the ``lcm-spy`` launcher of the lcm wheel with ``CLASSPATH`` holding that jar, so lcm-spy
decodes every ``cheetah_lcm`` message field by field. Needs a display (X11 or Wayland): without
one it says so in one line, with the ``xvfb-run`` command that gives it a virtual X server,
instead of letting Java die with a HeadlessException stack trace.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shlex
import sys

from tools.operate import gen_lcm_types
from common.lcm_url import add_lcm_url_argument, resolve_lcm_url

LCM_SPY_LAUNCHER = gen_lcm_types.LCM_WHEEL_ROOT / "bin" / "lcm-spy"
DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY")
EXIT_NO_DISPLAY = 2
NO_DISPLAY = ("lcm_spy_java: no display ($DISPLAY and $WAYLAND_DISPLAY are unset), and lcm-spy is a window; on a "
              "headless host run it under a virtual X server: xvfb-run -a python -m tools.operate.lcm_spy_java "
              "(xvfb-run is in Debian's xvfb package), or use the terminal spy: python -m tools.operate.spy")


def has_display(environ: dict[str, str] | None = None) -> bool:
    """Whether an X11 or Wayland display is set for the GUI."""
    environ = os.environ if environ is None else environ
    return any(environ.get(name) for name in DISPLAY_VARIABLES)


def spy_command(jar_path: pathlib.Path, lcm_url: str, environ: dict[str, str] | None = None) -> tuple[list[str], dict[str, str]]:
    """The lcm-spy argv and environment, with ``jar_path`` prepended to CLASSPATH."""
    environment = dict(os.environ if environ is None else environ)
    existing = environment.get("CLASSPATH")
    environment["CLASSPATH"] = os.pathsep.join([str(jar_path), existing] if existing else [str(jar_path)])
    return [str(LCM_SPY_LAUNCHER), f"--lcm-url={lcm_url}"], environment


def run(*, lcm_url: str, jar_path: pathlib.Path, rebuild: bool = False, print_only: bool = False) -> int:
    """Build the jar if needed, then print or exec the lcm-spy command."""
    if not print_only and not has_display():
        print(NO_DISPLAY, file=sys.stderr)
        return EXIT_NO_DISPLAY
    try:
        if rebuild or gen_lcm_types.jar_is_stale(jar_path):
            print(f"building {gen_lcm_types.build_jar(jar_path)}", file=sys.stderr)
    except gen_lcm_types.GenerationError as error:
        print(f"lcm_spy_java: {error}", file=sys.stderr)
        return 1
    argv, environment = spy_command(jar_path, lcm_url)
    print(f"CLASSPATH={shlex.quote(environment['CLASSPATH'])} {shlex.join(argv)}", flush=True)
    if print_only:
        return 0
    os.execve(argv[0], argv, environment)
    return 1  # not reached: execve replaces this process


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and open the Java lcm-spy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_lcm_url_argument(parser)
    parser.add_argument("--jar", type=pathlib.Path, default=gen_lcm_types.DEFAULT_JAR_PATH, help="types jar")
    parser.add_argument("--rebuild", action="store_true", help="rebuild the jar even when it is up to date")
    parser.add_argument("--print-command", action="store_true", help="build the jar, print the command, do not run")
    args = parser.parse_args(argv)
    return run(
        lcm_url=resolve_lcm_url(args.lcm_url),
        jar_path=args.jar,
        rebuild=args.rebuild,
        print_only=args.print_command,
    )


if __name__ == "__main__":
    sys.exit(main())
