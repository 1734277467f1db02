"""The adapter loop in process over memq://: which states it answers, repeats, restarts, the policy contract."""

from __future__ import annotations

import lcm
import numpy as np
import pytest

from adapter.adapter_loop import AdapterLoop, AdapterLoopConfig
from adapter.artifact_io import ArtifactFileError
from adapter.answering import AnswerSchedule, Arrival, HistoryBuffer
from adapter.lcm_bridge import AdapterLink, RobotStateSample
from adapter.policy import (Observation, OperatorSwitches, Policy, PolicyOutput, make_policy, policy_names,
                            register_policy)
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t
from common.typed_config import ConfigError

TICK_US = 2000
PERIOD_US = 20_000


def sample(sequence: int, utime: int | None = None, resent: bool = False) -> RobotStateSample:
    """A robot state at 500 Hz with recognisable numbers."""
    utime = sequence * TICK_US if utime is None else utime
    vector = np.array([0.1, 0.5, 0.0])
    return RobotStateSample(utime, sequence, np.zeros(3), vector, vector, np.zeros(3), np.zeros(3),
                            np.array([0.0, 0.0, 0.2]), np.full(4, 0.5), vector, vector, True, True, resent)


def test_schedule_answers_first_state_of_each_period_and_repeats() -> None:
    schedule = AnswerSchedule(PERIOD_US, restart_gap_us=1_000_000)
    arrivals = [schedule.classify(sample(n)) for n in range(21)]
    assert [n for n, a in enumerate(arrivals) if a is Arrival.NEW_TICK] == [0, 10, 20]
    assert schedule.classify(sample(20, resent=True)) is Arrival.REPEAT
    assert schedule.classify(sample(15)) is Arrival.OUT_OF_ORDER
    assert schedule.classify(sample(25)) is Arrival.INTERMEDIATE and schedule.sequence_gaps == 4
    assert schedule.classify(sample(0)) is Arrival.RESTART
    assert schedule.classify(sample(10)) is Arrival.NEW_TICK


def test_time_going_back_under_a_newer_sequence_is_out_of_order() -> None:
    """A state numbered after the last but stamped before it (a robot clock fault) never enters the history."""
    schedule = AnswerSchedule(PERIOD_US, restart_gap_us=1_000_000)
    for n in range(12):
        schedule.classify(sample(n))
    assert schedule.classify(sample(12, utime=5 * TICK_US)) is Arrival.OUT_OF_ORDER
    assert schedule.classify(sample(13)) is Arrival.INTERMEDIATE
    assert schedule.classify(sample(20, utime=100 * TICK_US)) is Arrival.NEW_TICK
    assert schedule.sequence_gaps == 1 + 6  # state 12 (rejected) and 14..19


def test_history_buffer_keeps_the_newest_in_order() -> None:
    buffer = HistoryBuffer(capacity=4)
    for n in range(6):
        buffer.append(sample(n))
    history = buffer.history()
    np.testing.assert_allclose(history.time_s, [0.004, 0.006, 0.008, 0.010])
    assert history.contact_phase.shape == (4, 4) and len(history) == 4


def _observation() -> Observation:
    buffer = HistoryBuffer(capacity=10)
    buffer.append(sample(0))
    state = sample(0)
    return Observation(0.0, 0, state.command_operator, state.command_total, state.contact_phase, state.velocity,
                       state.rpy, OperatorSwitches(), True, buffer.history())


@pytest.mark.parametrize("name", policy_names())
def test_every_registered_policy_keeps_the_contract(name: str) -> None:
    try:
        policy = make_policy(name)
    except ArtifactFileError as error:  # a learned policy whose models are not trained yet
        pytest.skip(f"policy {name!r} cannot be built here: {error}")
    assert isinstance(policy, Policy)
    policy.reset()
    output = policy.act(_observation())
    assert isinstance(output, PolicyOutput)
    assert output.tape.ndim == 2 and output.tape.shape[1] == 3 and 1 <= len(output.tape) <= command_tape_t.MAX_STEPS
    assert np.all(np.isfinite(output.tape))


def test_registry_rejects_unknown_names_and_keys() -> None:
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("no_such_policy")
    with pytest.raises(ConfigError, match="horizon"):
        make_policy("passthrough", {"horizon": 3})
    assert make_policy("passthrough", {"horizon_steps": 3}).act(_observation()).tape.shape == (3, 3)
    with pytest.raises(ValueError, match="already registered"):
        register_policy("passthrough", lambda raw: None)


class CountingPolicy:
    """Counts calls, returns a tape whose value is the call number."""

    def __init__(self) -> None:
        self.calls = 0
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, observation: Observation) -> PolicyOutput:
        self.calls += 1
        return PolicyOutput(np.full((5, 3), 0.01 * self.calls))


def _publish(memq: lcm.LCM, state: RobotStateSample) -> None:
    message = robot_state_t()
    message.utime, message.sequence = state.utime, state.sequence
    message.clock_mode = robot_state_t.CLOCK_LOCKSTEP
    message.flags = robot_state_t.FLAG_RESENT if state.resent else 0
    memq.publish(channels.ADAPTER_STATE, message.encode())


def test_loop_answers_every_tenth_state_and_repeats_without_advancing() -> None:
    memq = lcm.LCM("memq://")
    tapes, statuses = [], []
    memq.subscribe(channels.ADAPTER_TAPE, lambda _c, data: tapes.append(command_tape_t.decode(data)))
    memq.subscribe(channels.ADAPTER_STATUS, lambda _c, data: statuses.append(adapter_status_t.decode(data)))
    policy = CountingPolicy()
    factory = lambda **callbacks: AdapterLink("memq://", lcm_handle=memq, **callbacks)  # noqa: E731
    loop = AdapterLoop(policy, factory, AdapterLoopConfig(), log=lambda _: None)
    for n in range(21):
        _publish(memq, sample(n))
    _publish(memq, sample(20, resent=True))
    loop.serve_once(0.1)
    while memq.handle_timeout(0):
        pass
    assert policy.calls == 3 and policy.resets == 1
    assert [t.answers_sequence for t in tapes] == [0, 10, 20, 20]
    assert tapes[-1].sequence == tapes[-2].sequence and tapes[-1].delta_u == tapes[-2].delta_u
    assert statuses[-1].flags & adapter_status_t.FLAG_REPEATED_STATE
    assert tapes[1].answers_utime == 20_000 and tapes[1].step_s == pytest.approx(0.02)


def test_a_loop_period_the_policy_does_not_step_at_is_refused() -> None:
    """A link profile that changes the adapter period would silently break the DMDc model's step."""
    class FortyMillisecondPolicy:
        period_s = 0.04

        def reset(self) -> None:
            pass

    factory = lambda **callbacks: AdapterLink("memq://", lcm_handle=lcm.LCM("memq://"), **callbacks)  # noqa: E731
    with pytest.raises(ValueError, match="policy steps at 0.04 s but the adapter loop answers every 0.02 s"):
        AdapterLoop(FortyMillisecondPolicy(), factory, AdapterLoopConfig(), log=lambda _: None)
    assert make_policy("mpc").period_s == AdapterLoopConfig().period_s
