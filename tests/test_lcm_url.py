"""LCM URL resolution and the multicast self-test."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import yaml

from common import lcm_url

REPO_ROOT = pathlib.Path(lcm_url.__file__).resolve().parent.parent
LOCAL_URL = "udpm://239.255.76.67:7667?ttl=0"
UNOPENABLE_URL = "udpm://239.255.76.999:7667?ttl=0"


def test_resolution_order() -> None:
    environ = {lcm_url.LCM_URL_ENVIRONMENT_VARIABLE: "memq://from-env"}
    assert lcm_url.resolve_lcm_url("memq://explicit", "memq://config", environ) == "memq://explicit"
    assert lcm_url.resolve_lcm_url(None, "memq://config", environ) == "memq://from-env"
    assert lcm_url.resolve_lcm_url(None, "memq://config", {}) == "memq://config"
    assert lcm_url.resolve_lcm_url(None, None, {}) == lcm_url.DEFAULT_LCM_URL


def test_default_url_stays_on_this_host() -> None:
    assert lcm_url.url_ttl(lcm_url.DEFAULT_LCM_URL) == 0
    assert lcm_url.url_ttl("udpm://239.255.76.67:7667") == 0  # LCM's own default TTL
    real_robot = yaml.safe_load((REPO_ROOT / "config" / "real_robot.yaml").read_text())["lcm_url"]
    assert lcm_url.url_ttl(real_robot) == 1  # parsed only: the one profile allowed off this host
    assert lcm_url.url_ttl("memq://") is None


def test_memq_always_passes() -> None:
    assert lcm_url.multicast_self_test("memq://") == (True, "memq:// is in-process; no multicast needed")


def test_failure_is_one_line_with_the_fix() -> None:
    ok, message = lcm_url.multicast_self_test(UNOPENABLE_URL, timeout_s=0.2)
    assert not ok
    assert "\n" not in message and "sudo ip route add 224.0.0.0/4 dev lo" in message


def test_local_multicast_result_is_reported() -> None:
    ok, message = lcm_url.multicast_self_test(LOCAL_URL, timeout_s=1.0)
    assert ("works" in message) if ok else ("sudo ip" in message)


def test_tool_runs_as_subprocess() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "common.lcm_url", "--lcm-url", "memq://"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=30,
    )
    assert result.returncode == 0 and "memq://" in result.stdout
