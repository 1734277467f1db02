"""The operator watchdog: its ramp, the robot loop running it in real time only, and a real-time robot
whose operator is killed (commanded and true speed near zero within 1.5 s, back on a fresh command).

The cross-language check (the same bits in C++) is in tests/test_bridge.py. The no-false-trip run
is 60 s of real time (about 70 s of wall time with start-up): a robot alone with a light operator
process (a dozen lines publishing at 50 Hz), the cheapest live operator there is. It runs in a thread
beside the other tests of its group (tests/realtime_runs.py, started by tests/conftest.py).
"""

from __future__ import annotations

import re
import signal
import threading
import time

import lcm
import numpy as np
import pytest

from lcm_process_support import (StateWatcher, private_url, process_group, require_multicast, robot_argv,
                                 timeline_argv)
from realtime_runs import LIVE_S, OPERATOR_PERIOD_S
from lcm_types import channels
from lcm_types.cheetah_lcm import ground_truth_t, robot_state_t
from lcm_types.receiving import handle_pending
from robot_sim.operator_watchdog import OperatorWatchdog, ramp_to_zero, seconds_to_stop
from robot_sim.robot_loop_stats import parse_summary
from robot_sim.safety import SafetyConfig
from robot_sim.scenario import load_scenario

TICK_US = 2000
WALK = """- {t: 0.0, command: [0.0, 1.0, 0.0]}\n"""
KILL_AT_S = 4.0  # robot time the operator is killed, s (trotting at 1 m/s by then)
RESUME_AFTER_S = 2.0  # a new operator starts this long after the kill
RUN_S = KILL_AT_S + RESUME_AFTER_S + 3.0
STOP_WITHIN_S = 1.5  # the bound: commanded and true speed about zero this long after the kill
TRUE_SPEED_ABOUT_ZERO_MPS = 0.1  # a tenth of the 1 m/s walked: trotting in place sways the trunk by a few cm/s
WALL_TIMEOUT_S = 120.0
TRIP_LINE = re.compile(r"no operator command for [0-9.]+ s at ([0-9.]+) s")


def test_the_ramp_moves_each_axis_to_zero_and_stays() -> None:
    start = (0.4, 1.0, -0.3)
    assert ramp_to_zero(start, (4.0, 2.0, 2.0), 0.05) == [0.4 - 0.2, 1.0 - 0.1, -(0.3 - 0.1)]
    assert ramp_to_zero(start, (4.0, 2.0, 2.0), 0.5) == [0.0, 0.0, -0.0]
    assert ramp_to_zero(start, (4.0, 2.0, 2.0), 50.0) == [0.0, 0.0, -0.0]
    assert seconds_to_stop(np.array([0.0, 1.0, 0.0]), SafetyConfig()) == 0.5 + 0.5


def test_the_watchdog_trips_after_the_timeout_and_a_fresh_command_clears_it() -> None:
    watchdog = OperatorWatchdog(SafetyConfig())
    walking = np.array([0.2, 1.0, 0.0])
    assert watchdog.command(walking, 10_000_000) is walking and not watchdog.tripped  # not armed yet
    watchdog.heard(1_000_000)
    assert watchdog.command(walking, 1_500_000) is walking and not watchdog.tripped  # at the timeout, not beyond
    np.testing.assert_array_equal(watchdog.command(walking, 1_502_000), walking)  # trips: the ramp starts here
    assert watchdog.tripped and watchdog.trips == 1
    # 0.1 s on: yaw 0.2 - 4 * 0.1 stops at zero, v_x 1.0 - 2 * 0.1; whatever the operator variable holds
    np.testing.assert_array_equal(watchdog.command(np.zeros(3), 1_602_000), [0.0, 1.0 - 2.0 * 0.1, 0.0])
    watchdog.heard(1_700_000)
    assert not watchdog.tripped and watchdog.command(walking, 1_702_000) is walking


def test_a_zero_timeout_turns_it_off_and_bad_rates_are_refused() -> None:
    watchdog = OperatorWatchdog(SafetyConfig(operator_timeout_s=0.0))
    watchdog.heard(0)
    assert watchdog.command(np.ones(3), 100_000_000)[1] == 1.0 and not watchdog.tripped
    with pytest.raises(ValueError, match="operator_stop_deceleration"):
        SafetyConfig(operator_stop_deceleration=(4.0, 0.0, 2.0))
    with pytest.raises(ValueError, match="operator_timeout_s"):
        SafetyConfig(operator_timeout_s=-1.0)


def test_the_timeout_is_in_the_robots_safety_config_and_unknown_keys_are_refused(tmp_path) -> None:
    assert load_scenario().safety.operator_timeout_s == 0.5  # config/safety.yaml
    scenario = tmp_path / "slow_watchdog.yaml"
    scenario.write_text("safety: {operator_timeout_s: 1.5}\n")
    assert load_scenario(scenario).safety.operator_timeout_s == 1.5
    scenario.write_text("safety: {operator_timeout: 1.5}\n")
    with pytest.raises(ValueError, match="unknown key 'safety.operator_timeout'"):
        load_scenario(scenario)


# ---- a real-time robot whose operator is killed ------------------------------------------------

class TruthWatcher:
    """Records (robot time s, true body v_x, v_y) from the ground_truth channel in a thread."""

    def __init__(self, url: str):
        self.samples: list[tuple[float, float, float]] = []
        self._lcm = lcm.LCM(url)
        self._lcm.subscribe(channels.GROUND_TRUTH, self._record)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _record(self, _channel: str, data: bytes) -> None:
        truth = ground_truth_t.decode(data)
        self.samples.append((truth.utime * 1e-6, truth.velocity_body[0], truth.velocity_body[1]))

    def _serve(self) -> None:
        while not self._stop.is_set():
            handle_pending(self._lcm, 0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def _wait_for_robot_time(watcher: StateWatcher, t_s: float, robot) -> None:
    """Until the robot has published a state at ``t_s`` (or exited, or the wall timeout)."""
    deadline = time.monotonic() + WALL_TIMEOUT_S
    while watcher.latest_time_s < t_s and robot.returncode is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert watcher.latest_time_s >= t_s, robot.output[-3000:]


def test_killing_the_operator_stops_a_realtime_robot_and_a_new_one_drives_it_again(tmp_path) -> None:
    url = private_url()
    require_multicast(url)
    timeline = tmp_path / "walk.yaml"
    timeline.write_text(WALK)
    states, truth = StateWatcher(url), TruthWatcher(url)
    try:
        with process_group() as group:
            robot = group.start("robot", robot_argv(url, "realtime", RUN_S, "--ground-truth"))
            operator = group.start("operator", timeline_argv(url, str(timeline)))
            _wait_for_robot_time(states, KILL_AT_S, robot)
            operator.process.send_signal(signal.SIGKILL)
            operator.wait(5.0)
            killed_s = states.latest_time_s
            _wait_for_robot_time(states, killed_s + RESUME_AFTER_S, robot)
            group.start("operator again", timeline_argv(url, str(timeline)))
            assert robot.wait(WALL_TIMEOUT_S) == 0, robot.output[-3000:]
    finally:
        states.close()
        truth.close()
    _check_stop_and_resume(states.states, np.array(truth.samples), killed_s)
    summary = parse_summary(robot.output)
    assert summary["operator_timeouts"] == 1 and "ramping the command to zero" in robot.output, robot.output[-3000:]
    assert "resumed" in robot.output


def _check_stop_and_resume(seen, truth: np.ndarray, killed_s: float) -> None:
    """Walking before the kill; the watchdog's status, a zero command and a still trunk after; walking again."""
    time_s = np.array([state.utime * 1e-6 for state in seen])
    total = np.array([state.command_total for state in seen])
    status = np.array([state.status for state in seen])
    true_speed = np.hypot(truth[:, 1], truth[:, 2])
    walking = (truth[:, 0] > killed_s - 1.0) & (truth[:, 0] <= killed_s)
    assert true_speed[walking].mean() > 0.8, "the robot was not walking at 1 m/s when its operator was killed"
    tripped = time_s[status == robot_state_t.STATUS_OPERATOR_TIMEOUT]
    assert tripped.size and killed_s + 0.4 <= tripped.min() <= killed_s + 0.6, (killed_s, tripped[:3])
    after = (time_s >= killed_s + STOP_WITHIN_S) & (time_s < killed_s + RESUME_AFTER_S)
    assert after.any() and np.all(total[after] == 0.0), "the command is not zero 1.5 s after the kill"
    assert np.all(status[after] == robot_state_t.STATUS_OPERATOR_TIMEOUT)
    still = (truth[:, 0] >= killed_s + STOP_WITHIN_S) & (truth[:, 0] < killed_s + RESUME_AFTER_S)
    assert true_speed[still].mean() < TRUE_SPEED_ABOUT_ZERO_MPS, true_speed[still].mean()
    zero_s = time_s[(time_s > killed_s) & np.all(total == 0.0, axis=1)].min() - killed_s
    below_s = truth[(truth[:, 0] > killed_s) & (true_speed < TRUE_SPEED_ABOUT_ZERO_MPS), 0].min() - killed_s
    print(f"after the kill: tripped at +{tripped.min() - killed_s:.3f} s, command zero at +{zero_s:.3f} s, true speed "
          f"first below {TRUE_SPEED_ABOUT_ZERO_MPS} m/s at +{below_s:.3f} s, mean {true_speed[still].mean():.4f} m/s "
          f"over +{STOP_WITHIN_S}..+{RESUME_AFTER_S} s")
    resumed = time_s > killed_s + RESUME_AFTER_S
    assert np.any((status[resumed] == robot_state_t.STATUS_OK) & (total[resumed, 1] == 1.0)), "did not resume"


@pytest.mark.parametrize("mode", ["lockstep", "fast"])
def test_lockstep_and_fast_robots_never_trip(mode: str) -> None:
    """Robot time is not wall time there: a silent operator changes nothing (lockstep keeps its own rule)."""
    from test_robot_loop import FAST_TIMEOUTS, FakeAdapter, FakeSimulation
    from robot_sim.lcm_bridge import ClockMode, RobotLink
    from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
    from lcm_types.cheetah_lcm import velocity_command_t

    memq = lcm.LCM("memq://")
    FakeAdapter(memq)
    command = velocity_command_t()
    command.command = [0.0, 0.5, 0.0]
    sim = FakeSimulation()
    loop = RobotLoop(sim, lambda **callbacks: RobotLink("", lcm_handle=memq, **callbacks), ClockMode[mode.upper()],
                     RobotLoopConfig(**FAST_TIMEOUTS), log=lambda _line: None)
    memq.publish(channels.OPERATOR_COMMAND, command.encode())  # once, then silence
    stats = loop.run(1.2)
    assert stats.ticks == 600 and stats.operator_timeouts == 0 and stats.operator_timeout_ticks == 0
    assert all(total[1] >= 0.5 for total in sim.commands[5:])


def test_a_live_operator_never_trips_the_watchdog_in_60_s_of_real_time(live_operator_run) -> None:
    """60 s with commands every 20 ms from a process of their own: no trip. Then the operator is killed, and the
    same run trips once, after it. Robot time is read from the robot's own progress lines (every 2 s). The run
    (tests/realtime_runs.py) goes on beside the other tests of its group; this test, the group's last,
    waits for it and checks it."""
    output = live_operator_run.result()
    summary = parse_summary(output)
    trips = [float(match.group(1)) for match in TRIP_LINE.finditer(output)]
    print(f"60 s live operator: {summary['received']['operator_command']} commands, longest silence "
          f"{summary['operator_longest_silence_s']:.3f} s, trips at {trips} s of robot time")
    assert summary["operator_timeouts"] == 1 and len(trips) == 1, (trips, summary["operator_longest_silence_s"])
    assert trips[0] >= LIVE_S, f"tripped at {trips[0]} s of robot time with the operator still sending"
    assert summary["operator_longest_silence_s"] <= 0.5
    assert summary["received"]["operator_command"] > 0.9 * LIVE_S / OPERATOR_PERIOD_S, summary["received"]
