"""Your own policy in one flag (``--policy module:factory``) and the hello-world client, against the robot."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from adapter.policy import PassthroughPolicy, make_policy
from lcm_process_support import (REPO_ROOT, SHORT_TIMELINE, TEST_ENVIRONMENT, private_url, process_group,
                                 require_multicast, robot_argv)
from robot_sim.robot_loop_stats import parse_summary
from tools.operate.process_group import python_module, wait_for_line

USER_POLICY = '''
import numpy as np
from adapter.policy import PolicyOutput, TapeSource


class ConstantNudge:
    """Asks for config["vx"] m/s more than the operator, always."""

    def __init__(self, vx):
        self.tape = np.tile([0.0, vx, 0.0], (10, 1))

    def reset(self):
        pass

    def act(self, observation):
        return PolicyOutput(self.tape, source=TapeSource.SCRIPTED)


def make_policy(config):
    return ConstantNudge(float(config.get("vx", 0.1)))


def not_a_policy(config):
    return "a string"


NOT_CALLABLE = 3
'''
WALL_TIMEOUT_S = 120.0


@pytest.fixture
def user_module(tmp_path: pathlib.Path, monkeypatch) -> pathlib.Path:
    """A user's policy module on sys.path (as it is from the directory a user runs in)."""
    (tmp_path / "my_policy.py").write_text(USER_POLICY)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_user_factory_is_loaded_with_its_config(user_module: pathlib.Path) -> None:
    policy = make_policy("my_policy:make_policy", {"vx": 0.2})
    assert policy.tape[0, 1] == 0.2
    assert isinstance(make_policy("passthrough"), PassthroughPolicy)  # the registry is unchanged


@pytest.mark.parametrize("name, says", [
    ("no_such_module_here:make_policy", "cannot import module 'no_such_module_here'"),
    ("my_policy:missing", "has no attribute 'missing'"),
    ("my_policy:NOT_CALLABLE", "has a non-callable 'NOT_CALLABLE'"),
    ("my_policy:not_a_policy", "returned str, not a policy"),
    ("my_policy:", "give it as module:factory"),
    ("no_colon_and_unknown", "unknown policy 'no_colon_and_unknown'"),
])
def test_a_bad_user_policy_is_a_clear_error(user_module: pathlib.Path, name: str, says: str) -> None:
    with pytest.raises(ValueError, match=says.replace("(", r"\(")):
        make_policy(name, {})


def test_the_adapter_process_refuses_a_missing_module_in_one_line() -> None:
    result = subprocess.run(python_module("adapter.adapter_process", "--policy", "nowhere_to_be_found:make",
                                          "--lcm-url", "memq://"), cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stdout + result.stderr
    assert "configuration error: policy 'nowhere_to_be_found:make': cannot import module" in result.stdout


def test_a_user_policy_drives_the_robot_in_lockstep(tmp_path: pathlib.Path) -> None:
    """The launcher with --policy my_policy:make_policy: every tape the robot plays is the user's."""
    url = private_url()
    require_multicast(url)
    (tmp_path / "my_policy.py").write_text(USER_POLICY)
    (tmp_path / "nudge.yaml").write_text("vx: 0.15\n")
    environment = {**TEST_ENVIRONMENT, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(REPO_ROOT)])}
    result = subprocess.run(python_module("tools.operate.launch", "--lcm-url", url, "--timeline", SHORT_TIMELINE,
                                          "--mode", "lockstep", "--duration", "1.0", "--policy", "my_policy:make_policy",
                                          "--policy-config", str(tmp_path / "nudge.yaml"), "--timeout",
                                          str(WALL_TIMEOUT_S)),
                            cwd=REPO_ROOT, env=environment, capture_output=True, text=True, timeout=WALL_TIMEOUT_S + 30)
    assert result.returncode == 0, result.stdout[-3000:]
    summary = parse_summary(result.stdout)
    assert summary["tapes_accepted"] >= 45 and summary["max_abs_delta_u"] == 0.15, summary
    assert summary["tape_ticks"] >= 450 and summary["misses"] == 0


def test_the_hello_client_drives_a_realtime_robot_and_prints_its_state() -> None:
    url = private_url()
    require_multicast(url)
    with process_group() as group:
        robot = group.start("robot", robot_argv(url, "realtime", 0))  # until stopped
        assert wait_for_line(robot, "robot: stood up", WALL_TIMEOUT_S), robot.output[-3000:]
        client = subprocess.run([sys.executable, str(REPO_ROOT / "examples" / "hello_client.py"), "--lcm-url", url,
                                 "--vx", "0.5", "--seconds", "3"], cwd=REPO_ROOT,
                                env={**TEST_ENVIRONMENT, "PYTHONPATH": str(REPO_ROOT)}, capture_output=True,
                                text=True, timeout=WALL_TIMEOUT_S)
        assert robot.stop() == 0, robot.output[-3000:]
    assert client.returncode == 0, client.stderr[-2000:]
    lines = [line for line in client.stdout.splitlines() if line.startswith("t=")]
    assert len(lines) >= 5, client.stdout
    speeds = [float(line.split("v_x=")[1].split()[0]) for line in lines]
    assert "u=[0.0, 0.5, 0.0]" in lines[-1] and "status=0" in lines[-1]
    assert speeds[-1] > 0.3 and np.mean(speeds[-3:]) > np.mean(speeds[:2]), speeds
