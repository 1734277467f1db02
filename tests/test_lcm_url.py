"""LCM URL resolution and the multicast self-test."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import urllib.parse

import yaml

from common import lcm_url

REPO_ROOT = pathlib.Path(lcm_url.__file__).resolve().parent.parent
LOCAL_URL = "udpm://239.255.76.67:7667?ttl=0"
UNOPENABLE_URL = "udpm://239.255.76.999:7667?ttl=0"


def test_resolution_order() -> None:
    """--lcm-url, then --config's lcm_url, then $LCM_DEFAULT_URL, then the ttl=0 default."""
    environ = {lcm_url.LCM_URL_ENVIRONMENT_VARIABLE: "memq://from-env"}
    assert lcm_url.resolve_lcm_url_source("memq://explicit", "memq://config", environ) == ("memq://explicit",
                                                                                          "--lcm-url")
    assert lcm_url.resolve_lcm_url_source(None, "memq://config", environ) == ("memq://config", "--config")
    assert lcm_url.resolve_lcm_url_source(None, None, environ) == ("memq://from-env", "$LCM_DEFAULT_URL")
    assert lcm_url.resolve_lcm_url(None, "memq://config", {}) == "memq://config"
    assert lcm_url.resolve_lcm_url(None, None, {}) == lcm_url.DEFAULT_LCM_URL


def test_a_set_aside_environment_url_is_said_in_one_line() -> None:
    environ = {lcm_url.LCM_URL_ENVIRONMENT_VARIABLE: "memq://from-env"}
    note = lcm_url.overridden_environment_note(None, "memq://config", environ)
    assert note is not None and "\n" not in note
    assert "memq://config from --config" in note and "$LCM_DEFAULT_URL=memq://from-env is set aside" in note
    assert lcm_url.overridden_environment_note(None, None, environ) is None  # the environment won
    assert lcm_url.overridden_environment_note(None, "memq://from-env", environ) is None  # the same URL
    assert lcm_url.overridden_environment_note("memq://x", None, {}) is None  # nothing set


def test_a_robot_given_a_config_uses_its_url_over_the_environment(tmp_path: pathlib.Path) -> None:
    """The issue's case: $LCM_DEFAULT_URL set in the shell no longer outranks --config silently."""
    import os
    import random

    ports = random.SystemRandom().sample(range(20_000, 60_000), 2)
    profile_url, environment_url = (f"udpm://239.255.76.67:{port}?ttl=0" for port in ports)
    profile = tmp_path / "profile.yaml"
    profile.write_text(f"lcm_url: \"{profile_url}\"\n")
    environment = {**os.environ, lcm_url.LCM_URL_ENVIRONMENT_VARIABLE: environment_url}
    result = subprocess.run([sys.executable, "-m", "robot_sim.robot_process", "--mode", "fast", "--duration", "0.02",
                             "--config", str(profile)], cwd=REPO_ROOT, env=environment, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert f"LCM URL {profile_url} from --config; $LCM_DEFAULT_URL={environment_url} is set aside" in result.stdout
    started = next(line for line in result.stdout.splitlines() if line.startswith("robot: stood up"))
    assert f"LCM {profile_url}" in started and environment_url not in started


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
    assert "\n" not in message and "sudo ip route replace 224.0.0.0/4 dev lo" in message


def test_local_multicast_result_is_reported() -> None:
    ok, message = lcm_url.multicast_self_test(LOCAL_URL, timeout_s=1.0)
    assert ("works" in message) if ok else ("sudo ip" in message)


def test_tool_runs_as_subprocess() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "common.lcm_url", "--lcm-url", "memq://"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=30,
    )
    assert result.returncode == 0 and "memq://" in result.stdout


def test_private_urls_stay_on_this_host_below_the_ephemeral_ports(monkeypatch, tmp_path: pathlib.Path) -> None:
    """An LCM send socket holds an ephemeral port without SO_REUSEADDR: a run's URL must never take one."""
    ranges = tmp_path / "ip_local_port_range"
    ranges.write_text("32768\t60999\n")
    monkeypatch.setattr(lcm_url, "EPHEMERAL_PORT_RANGE", str(ranges))
    ports = set()
    for _ in range(2000):
        parsed = urllib.parse.urlparse(lcm_url.private_udpm_url())
        assert parsed.scheme == "udpm" and lcm_url.url_ttl(lcm_url.private_udpm_url()) == 0
        assert parsed.port % 2 == 0 and lcm_url.PRIVATE_PORT_LOW <= parsed.port and parsed.port + 1 < 32768
        ports.add(parsed.port)
    assert len(ports) > 1000  # drawn at random, not one port for every run
    ranges.write_text("not a range")
    assert urllib.parse.urlparse(lcm_url.private_udpm_url()).port + 1 < 32768  # the kernel's default when unreadable
