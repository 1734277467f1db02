"""A lockstep point's state goes out between the two halves of its tick (the adapter answers while the physics
runs), a fall in that physics sends it again as FALLEN, and a real simulation sends the bytes it sent before."""

from __future__ import annotations

import functools

import lcm
import numpy as np
from test_robot_loop import FAST_TIMEOUTS, FakeAdapter, FakeSimulation

from lcm_types.cheetah_lcm import robot_state_t
from robot_sim.lcm_bridge import ClockMode, RobotLink, encode_state, state_flags
from robot_sim.robot_loop import RobotLoop, RobotLoopConfig
from robot_sim.scenario import load_scenario
from robot_sim.simulation import RobotStatus, build_simulation

TICKS_PER_POINT = 10


class HalvesSimulation(FakeSimulation):
    """The fake simulation, noting what was on the wire when each tick's second half ran; falls at ``fall_tick``."""

    def __init__(self, sent: list[int], fall_tick: int | None = None) -> None:
        super().__init__()
        self.sent, self.fall_tick = sent, fall_tick
        self.sent_before_finish: list[tuple[int, list[int]]] = []

    def finish_step(self):
        tick = self.ticks - 1
        self.sent_before_finish.append((tick, list(self.sent)))
        if tick == self.fall_tick:
            self.fallen, self.fall = True, "test fall"
            self.state = type(self.state)(**{**vars(self.state), "status": RobotStatus.FALLEN})
        return self.state


def _run(fall_tick: int | None = None, duration_s: float = 0.1):
    """A lockstep run of the fake simulation; every state published (sequence, status), in order."""
    memq = lcm.LCM("memq://")
    sent: list[int] = []
    statuses: list[tuple[int, int]] = []
    FakeAdapter(memq)
    sim = HalvesSimulation(sent, fall_tick)
    factory = functools.partial(RobotLink, "memq://", lcm_handle=memq)
    loop = RobotLoop(sim, factory, ClockMode.LOCKSTEP, RobotLoopConfig(**FAST_TIMEOUTS), log=lambda _: None)
    publish = loop.link.publish_state

    def record(message) -> None:
        state = robot_state_t.decode(message.data)
        sent.append(state.sequence)
        statuses.append((state.sequence, state.status))
        publish(message)

    loop.link.publish_state = record
    return sim, loop.run(duration_s), statuses


def test_a_lockstep_point_is_sent_before_the_second_half_of_its_tick() -> None:
    sim, stats, statuses = _run()
    assert stats.answered == stats.lockstep_points == 5 and sim.begun == 5
    for tick, sent in sim.sent_before_finish:
        assert sent[-1] == tick  # the state was out when the second half began
    assert [sequence for sequence, _ in statuses] == list(range(50))  # each state once, in order


def test_a_fall_in_the_physics_of_a_lockstep_tick_sends_the_state_again_fallen() -> None:
    sim, stats, statuses = _run(fall_tick=2 * TICKS_PER_POINT)
    assert stats.fell
    assert statuses[-2:] == [(20, robot_state_t.STATUS_OK), (20, robot_state_t.STATUS_FALLEN)]
    assert [sequence for sequence, _ in statuses[:-1]] == list(range(21))


def test_the_state_of_the_first_half_is_the_state_of_the_whole_step() -> None:
    """The bytes a lockstep point sends early are the bytes ``step`` gives, tick after tick with kicks and tapes."""
    whole, halves = (build_simulation(load_scenario("config/scenarios/impulses_fig6.yaml"), seed=4) for _ in range(2))
    whole.reset()
    halves.reset()
    rng = np.random.default_rng(2)
    for tick in range(1500):
        command, delta = np.array([0.0, 1.0, 0.0]), rng.uniform(-0.1, 0.1, 3)
        early = halves.begin_step(command, delta)
        early_bytes = _bytes(early, tick)
        final = halves.finish_step()
        reference = whole.step(command, delta)
        assert early_bytes == _bytes(reference, tick) == _bytes(final, tick)
    np.testing.assert_array_equal(whole.plant.data.qpos, halves.plant.data.qpos)


def _bytes(state, tick: int) -> bytes:
    """The published bytes of a state (no tape playing)."""
    from robot_sim.command_mux import CommandMux

    playback = CommandMux().command(state.command_operator, tick * 2000)
    return encode_state(state, tick * 2000, tick, playback, ClockMode.LOCKSTEP, state_flags(playback)).data
