"""The Java types jar builds and the lcm-spy command line carries it on CLASSPATH."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys
import zipfile

import pytest

from tools.operate import gen_lcm_types, lcm_spy_java

LOCAL_URL = "udpm://239.255.76.67:7667?ttl=0"


def test_spy_command_prepends_the_jar() -> None:
    argv, environment = lcm_spy_java.spy_command(pathlib.Path("/x/types.jar"), LOCAL_URL, {"CLASSPATH": "/y.jar"})
    assert argv == [str(lcm_spy_java.LCM_SPY_LAUNCHER), f"--lcm-url={LOCAL_URL}"]
    assert environment["CLASSPATH"] == "/x/types.jar:/y.jar"
    assert lcm_spy_java.LCM_SPY_LAUNCHER.is_file()


@pytest.mark.skipif(shutil.which("javac") is None or shutil.which("jar") is None, reason="no JDK (javac, jar)")
def test_jar_builds_with_every_class(tmp_path: pathlib.Path) -> None:
    jar_path = tmp_path / "cheetah_lcm.jar"
    result = subprocess.run(
        [sys.executable, "-m", "tools.operate.lcm_spy_java", "--print-command", "--lcm-url", LOCAL_URL, "--jar", str(jar_path)],
        cwd=gen_lcm_types.REPO_ROOT, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert f"CLASSPATH={jar_path}" in result.stdout and "ttl=0" in result.stdout
    with zipfile.ZipFile(jar_path) as jar:
        classes = {name for name in jar.namelist() if name.endswith(".class")}
    expected = {f"{gen_lcm_types.LCM_PACKAGE}/{source.stem}.class" for source in gen_lcm_types.lcm_sources()}
    assert classes == expected
    assert not gen_lcm_types.jar_is_stale(jar_path)
