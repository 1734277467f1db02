"""The robot loop in process over memq:// with a fake simulation: lockstep answers, resends, misses, a
vanished adapter, operator sync and the e-stop, without any physics."""

from __future__ import annotations

import types

import lcm
import numpy as np
import pytest

from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t, robot_state_t, velocity_command_t
from robot_sim.lcm_bridge import ClockMode, RobotLink
from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
from robot_sim.scenario import ScenarioConfig
from robot_sim.simulation import RobotStatus

CONTROL_DT_S = 0.002
FAST_TIMEOUTS = dict(lockstep_timeout_s=0.01, lockstep_resends=2, startup_wait_s=0.05, report_every_s=0.0)


class FakeSimulation:
    """Steps time and echoes the command; nothing falls. ``roll_at(tick)`` gives the estimated roll (rad)."""

    control_dt = CONTROL_DT_S
    fallen = False
    fall = None
    scenario = ScenarioConfig()

    def __init__(self, roll_at=lambda tick: 0.0) -> None:
        self.ticks = 0
        self.commands: list[np.ndarray] = []
        self.roll_at = roll_at
        self.state = None
        self.estopped = False
        self.begun = 0  # ticks stepped in two halves (lockstep points)

    def estop(self) -> None:
        self.estopped = True

    def step(self, command: np.ndarray, delta_u: np.ndarray) -> types.SimpleNamespace:
        rpy = np.array([self.roll_at(self.ticks), 0.0, 0.0])
        estimate = types.SimpleNamespace(position=np.zeros(3), velocity_world=np.zeros(3), velocity_body=np.zeros(3),
                                         rpy=rpy, omega_body=np.zeros(3), omega_world=np.zeros(3),
                                         quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]))
        state = types.SimpleNamespace(time_s=self.ticks * CONTROL_DT_S, estimate=estimate,
                                      contact_phase=np.zeros(4), stance_progress=np.zeros(4),
                                      command_operator=np.array(command), command_total=command + delta_u,
                                      status=RobotStatus.OK)
        self.ticks += 1
        self.commands.append(command + delta_u)
        self.state = state
        return state

    def begin_step(self, command: np.ndarray, delta_u: np.ndarray) -> types.SimpleNamespace:
        self.begun += 1
        return self.step(command, delta_u)

    def finish_step(self) -> types.SimpleNamespace:
        return self.state


class FakeAdapter:
    """Answers lockstep-point states on the shared memq with a constant tape, unless told to drop some."""

    def __init__(self, memq: lcm.LCM, drop_first_of: frozenset[int] = frozenset(), silent: bool = False,
                 operator: bool = False):
        self.memq, self.drop_first_of, self.silent, self.operator = memq, drop_first_of, silent, operator
        self.seen: list[tuple[int, bool]] = []
        memq.subscribe(channels.ADAPTER_STATE, self._answer)

    def _answer(self, _channel: str, data: bytes) -> None:
        state = robot_state_t.decode(data)
        resent = bool(state.flags & robot_state_t.FLAG_RESENT)
        self.seen.append((state.sequence, resent))
        if self.silent or state.sequence % 10 or (state.sequence in self.drop_first_of and not resent):
            return
        tape = command_tape_t()
        tape.sequence, tape.answers_sequence, tape.answers_utime = state.sequence + 1, state.sequence, state.utime
        tape.step_s, tape.num_steps, tape.delta_u = 0.02, 10, [[0.0, 0.1, 0.0]] * 10
        self.memq.publish(channels.ADAPTER_TAPE, tape.encode())
        if self.operator:
            command = velocity_command_t()
            command.utime, command.command = state.utime, [0.0, 0.5, 0.0]
            self.memq.publish(channels.OPERATOR_COMMAND, command.encode())


def _loop(memq: lcm.LCM, sim: FakeSimulation, **options) -> RobotLoop:
    config = RobotLoopConfig(**{**FAST_TIMEOUTS, **options.pop("config", {})})
    factory = lambda **callbacks: RobotLink("memq://", lcm_handle=memq, **callbacks)  # noqa: E731
    return RobotLoop(sim, factory, ClockMode.LOCKSTEP, config, log=lambda _: None, **options)


def test_every_lockstep_point_is_answered_and_the_tape_is_played() -> None:
    memq, sim = lcm.LCM("memq://"), FakeSimulation()
    FakeAdapter(memq)
    stats = _loop(memq, sim).run(0.2)
    assert (stats.ticks, stats.lockstep_points, stats.answered, stats.misses, stats.resends) == (100, 10, 10, 0, 0)
    assert stats.tape_ticks == 99  # all but tick 0, which runs before the first answer
    np.testing.assert_allclose(sim.commands[-1], [0.0, 0.1, 0.0])


def test_lost_state_is_resent_and_answered_without_a_miss() -> None:
    memq, sim = lcm.LCM("memq://"), FakeSimulation()
    adapter = FakeAdapter(memq, drop_first_of=frozenset({30}))
    stats = _loop(memq, sim).run(0.1)
    assert stats.resends == 1 and stats.misses == 0 and stats.answered == 5
    assert (30, True) in adapter.seen


def test_silent_adapter_counts_misses_then_runs_free() -> None:
    memq, sim = lcm.LCM("memq://"), FakeSimulation()
    FakeAdapter(memq, silent=True)
    stats = _loop(memq, sim).run(0.2)
    assert stats.ticks == 100 and stats.answered == 0 and stats.misses == 10
    assert stats.resends == 2 * (RobotLoopConfig().max_consecutive_misses - 1)  # no waits once it is taken as gone
    assert stats.tape_ticks == 0


def test_operator_sync_applies_commands_at_lockstep_points() -> None:
    memq, sim = lcm.LCM("memq://"), FakeSimulation()
    FakeAdapter(memq, operator=True)
    stats = _loop(memq, sim, sync_operator=True).run(0.1)
    assert stats.operator_late == 0 and stats.misses == 0
    np.testing.assert_allclose(sim.commands[1], [0.0, 0.6, 0.0])  # u from the answer to state 0, plus the tape


def test_estop_zeroes_the_command_and_ignores_tapes() -> None:
    memq, sim = lcm.LCM("memq://"), FakeSimulation()
    FakeAdapter(memq)
    loop = _loop(memq, sim)
    stop = velocity_command_t()
    stop.command, stop.flags = [0.0, 1.0, 0.0], velocity_command_t.FLAG_ESTOP
    memq.publish(channels.OPERATOR_COMMAND, stop.encode())
    published = []
    memq.subscribe(channels.ADAPTER_STATE, lambda _c, data: published.append(robot_state_t.decode(data)))
    loop.run(0.06)
    assert all(np.all(command == 0.0) for command in sim.commands[1:])
    assert published[-1].status == robot_state_t.STATUS_ESTOP
    assert sim.estopped  # the simulation's damped stand-down is latched


def test_a_tilted_state_gives_safety_fallback_until_level_for_hold_s() -> None:
    """Roll 0.6 rad (limit 0.5) during ticks 10..19: tapes ignored, STATUS_SAFETY_FALLBACK, back after 1 s."""
    memq, sim = lcm.LCM("memq://"), FakeSimulation(roll_at=lambda tick: 0.6 if 10 <= tick < 20 else 0.0)
    FakeAdapter(memq)
    published = []
    memq.subscribe(channels.ADAPTER_STATE, lambda _c, data: published.append(robot_state_t.decode(data)))
    stats = _loop(memq, sim).run(1.2)
    status = {message.sequence: message.status for message in published}
    assert status[5] == robot_state_t.STATUS_OK and np.isclose(sim.commands[5][1], 0.1)  # tape playing
    assert status[12] == status[500] == robot_state_t.STATUS_SAFETY_FALLBACK
    assert np.all([command[1] == 0.0 for command in sim.commands[12:500]])  # tapes ignored
    assert status[530] == robot_state_t.STATUS_OK and np.isclose(sim.commands[540][1], 0.1)
    assert stats.safety_fallbacks == 1


@pytest.mark.parametrize("period_s", [0.021, 0.001])
def test_adapter_period_must_be_whole_ticks(period_s: float) -> None:
    with pytest.raises(ValueError, match="whole number of control ticks"):
        _loop(lcm.LCM("memq://"), FakeSimulation(), config={"adapter_period_s": period_s})


def test_pacer_tells_a_host_stall_from_a_slow_tick():
    from robot_sim.pacing import DeadlinePacer

    pacer = DeadlinePacer(0.002, max_catch_up_ticks=10)
    pacer.start(0.0)
    now = 0.0
    start_next, _ = pacer.finish_tick(now + 0.0002, now)  # on time
    now = start_next + 0.015  # the wait woke 15 ms late (a stall): the next ticks catch up
    late = 0
    for _ in range(12):
        start_next, overran = pacer.finish_tick(now + 0.0002, now)
        late += overran
        now = max(start_next, now + 0.0002)
    assert late == pacer.stats.overruns >= 7 and pacer.stats.late_events == 1 and pacer.stats.runtime_overruns == 0
    start_next, overran = pacer.finish_tick(start_next + 0.0025, start_next)  # a tick that computes 2.5 ms
    assert overran and pacer.stats.runtime_overruns == 1 and pacer.stats.late_events == 2
    assert abs(pacer.stats.worst_runtime_s - 0.0025) < 1e-12
