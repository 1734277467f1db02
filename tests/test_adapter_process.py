"""The adapter process as a console tool: it answers a fake robot's states, then stops cleanly."""

from __future__ import annotations

import subprocess
import time

import lcm

from adapter.adapter_stats import parse_summary
from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, adapter_argv, private_url, process_group, require_multicast
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t
from lcm_types.receiving import handle_pending
from tools.operate.process_group import wait_for_line

WALL_TIMEOUT_S = 30.0


def test_answers_states_of_a_fake_robot() -> None:
    url = private_url()
    require_multicast(url)
    handle = lcm.LCM(url)
    tapes, statuses = [], []
    handle.subscribe(channels.ADAPTER_TAPE, lambda _c, data: tapes.append(command_tape_t.decode(data)))
    handle.subscribe(channels.ADAPTER_STATUS, lambda _c, data: statuses.append(adapter_status_t.decode(data)))
    with process_group() as group:
        adapter = group.start("adapter", adapter_argv(url))
        assert wait_for_line(adapter, "waiting for robot states", WALL_TIMEOUT_S), adapter.output
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while not statuses and time.monotonic() < deadline:  # WAITING status while idle
            handle_pending(handle, 0.1)
        for sequence in range(0, 31):
            state = robot_state_t()
            state.sequence, state.utime, state.clock_mode = sequence, sequence * 2000, robot_state_t.CLOCK_LOCKSTEP
            handle.publish(channels.ADAPTER_STATE, state.encode())
            time.sleep(0.001)
        while len(tapes) < 4 and time.monotonic() < deadline:
            handle_pending(handle, 0.1)
        code = adapter.stop()
    assert statuses[0].mode == adapter_status_t.MODE_WAITING and statuses[0].answers_sequence == -1
    assert [tape.answers_sequence for tape in tapes] == [0, 10, 20, 30]
    assert all(tape.num_steps == 10 and tape.policy == command_tape_t.POLICY_ZERO for tape in tapes)
    summary = parse_summary(adapter.output)
    assert code == 0 and summary["ticks"] == 4 and summary["received"]["adapter_state"] == 31


def test_unknown_policy_is_a_start_up_failure() -> None:
    result = subprocess.run(adapter_argv("memq://") + ["--policy", "nonsense"], cwd=REPO_ROOT, env=TEST_ENVIRONMENT,
                            capture_output=True, text=True, timeout=WALL_TIMEOUT_S)
    assert result.returncode == 2 and "unknown policy" in result.stdout
