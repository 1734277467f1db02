"""Link profiles: strict loading, the receive-buffer option, and TTL above 0 only where chosen on purpose."""

from __future__ import annotations

import pathlib
import re

import pytest

from adapter.adapter_loop import AdapterLoopConfig
from robot_sim.robot_loop import RobotLoopConfig
from common.typed_config import ConfigError
from common.lcm_url import url_ttl
from common.link_profile import load_profile, with_receive_buffer

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
REAL_ROBOT_PROFILE = REPO_ROOT / "config" / "real_robot.yaml"
TTL_PATTERN = re.compile(r"[?&]ttl=(\d+)")


def test_real_robot_profile_loads_every_section() -> None:
    profile = load_profile(REAL_ROBOT_PROFILE)
    assert url_ttl(profile.lcm_url) == 1
    assert profile.section("adapter_process", AdapterLoopConfig).period_s == 0.02
    assert profile.section("robot_process", RobotLoopConfig).command_mux.max_tape_steps == 200


def test_no_profile_means_defaults() -> None:
    profile = load_profile(None)
    assert profile.lcm_url is None and profile.section("robot_process", RobotLoopConfig) == RobotLoopConfig()


def test_unknown_keys_are_errors(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("lcm_url: memq://\nrobot_proces: {}\n")
    with pytest.raises(ConfigError, match="unknown key 'robot_proces'"):
        load_profile(path)
    path.write_text("adapter_process: {period: 0.02}\n")
    with pytest.raises(ConfigError, match="period"):
        load_profile(path).section("adapter_process", AdapterLoopConfig)


def test_receive_buffer_is_added_only_to_udpm_without_one() -> None:
    assert with_receive_buffer("udpm://239.255.76.67:7667?ttl=0", 1000) == \
        "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=1000"
    assert with_receive_buffer("udpm://239.255.76.67:7667", 1000) == "udpm://239.255.76.67:7667?recv_buf_size=1000"
    assert with_receive_buffer("udpm://h:1?recv_buf_size=5&ttl=0", 1000) == "udpm://h:1?recv_buf_size=5&ttl=0"
    assert with_receive_buffer("memq://", 1000) == "memq://"


def _ttl_values(path: pathlib.Path) -> list[int]:
    return [int(value) for value in TTL_PATTERN.findall(path.read_text())]


def test_only_the_real_robot_profile_leaves_the_host() -> None:
    assert set(_ttl_values(REAL_ROBOT_PROFILE)) == {1}
    sources = [*(REPO_ROOT / "config").rglob("*.yaml"), REPO_ROOT / "tests" / "lcm_process_support.py",
               *[path for folder in ("robot_sim", "adapter", "tools", "common") for path in (REPO_ROOT / folder).rglob("*.py")]]
    for path in sources:
        if path != REAL_ROBOT_PROFILE:
            assert all(ttl == 0 for ttl in _ttl_values(path)), path
