"""Operator timeline: file checks, piecewise-constant lookup, and the publisher following robot time."""

from __future__ import annotations

import pathlib
import time

import lcm
import numpy as np
import pytest

from lcm_process_support import REPO_ROOT, private_url, process_group, require_multicast, timeline_argv
from lcm_types import channels
from lcm_types.cheetah_lcm import robot_state_t, velocity_command_t
from lcm_types.receiving import handle_pending
from tools.operate.operator_timeline import TimelineError, load_timeline
from tools.operate.process_group import wait_for_line

WALL_TIMEOUT_S = 30.0


def test_lookup_and_flags(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "timeline.yaml"
    path.write_text("- {t: 0.5, command: [0, 0.5, 0]}\n"
                    "- {t: 2, command: [0.2, 1, 0], flags: [adaptation_enable, mlp_finetune]}\n")
    timeline = load_timeline(path)
    assert timeline.at(0.0)[0].tolist() == [0.0, 0.0, 0.0]
    assert timeline.at(0.5)[0].tolist() == [0.0, 0.5, 0.0] and timeline.at(0.5)[1] == 0
    command, flags = timeline.at(9.0)
    assert command.tolist() == [0.2, 1.0, 0.0]
    assert flags == velocity_command_t.FLAG_ADAPTATION_ENABLE | velocity_command_t.FLAG_MLP_FINETUNE


@pytest.mark.parametrize("text, message", [
    ("[]", "non-empty"), ("- {t: 1, command: [0, 1]}", "command must be"),
    ("- {t: 1}\n- {t: 0.5}", "must not decrease"), ("- {t: 0, speed: 1}", "needs keys"),
    ("- {t: 0, flags: [turbo]}", "flags must be"),
])
def test_malformed_timelines_are_rejected(tmp_path: pathlib.Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(TimelineError, match=message):
        load_timeline(path)


def test_shipped_timelines_load() -> None:
    for path in (REPO_ROOT / "config" / "timelines").glob("*.yaml"):
        assert load_timeline(path).times_s[0] == 0.0


def test_publisher_answers_robot_time() -> None:
    url = private_url()
    require_multicast(url)
    handle = lcm.LCM(url)
    commands: list[velocity_command_t] = []
    handle.subscribe(channels.OPERATOR_COMMAND, lambda _c, data: commands.append(velocity_command_t.decode(data)))
    with process_group() as group:
        operator = group.start("operator", timeline_argv(url))
        assert wait_for_line(operator, "operator: timeline", WALL_TIMEOUT_S), operator.output
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while not commands and time.monotonic() < deadline:
            handle_pending(handle, 0.1)
        state = robot_state_t()
        state.sequence, state.utime = 1500, 3_000_000  # robot time 3 s: second entry of short_walk
        handle.publish(channels.ADAPTER_STATE, state.encode())
        while not any(c.utime == 3_000_000 for c in commands) and time.monotonic() < deadline:
            handle_pending(handle, 0.1)
        code = operator.stop()
    assert commands[0].utime == 0 and np.allclose(commands[0].command, [0.0, 0.3, 0.0])  # keepalive before states
    answer = next(c for c in commands if c.utime == 3_000_000)
    assert np.allclose(answer.command, [0.0, 0.6, 0.0]) and code == 0


def test_the_timeline_runs_under_sched_fifo_when_asked() -> None:
    from common.realtime import OPERATOR_RT_PRIORITY, RealtimeRefused, request_from_arguments

    try:
        request_from_arguments(OPERATOR_RT_PRIORITY, None)
    except RealtimeRefused as refusal:
        pytest.skip(f"real-time scheduling is refused here: {refusal}")
    url = private_url()
    require_multicast(url)
    with process_group() as group:
        operator = group.start("operator", timeline_argv(url) + ["--rt-priority", "--duration", "1"])
        assert wait_for_line(operator, "operator: timeline", WALL_TIMEOUT_S), operator.output
        code = operator.wait(WALL_TIMEOUT_S)
    assert code == 0 and f"SCHED_FIFO priority {OPERATOR_RT_PRIORITY} on the loop's thread" in operator.output
