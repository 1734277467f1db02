"""The adapter's LCM edge: the only adapter module that knows the wire types.

Incoming: robot_state_t on ``adapter_state`` becomes ``RobotStateSample`` and velocity_command_t
on ``operator_command`` becomes ``OperatorSample`` (plain values, handed to callbacks). The adapter
never subscribes to ``ground_truth``. Outgoing: ``encode_tape`` and ``encode_status`` build the
command_tape_t and adapter_status_t bytes that ``AdapterLink`` publishes; ``encode_tape`` packs
with one ``struct`` per tape length (``lcm_types.tape_layout``), and ``encode_tape_message`` (the
generated class) stays as its byte-equal reference. Bad packets are counted per channel and reason
in ``AdapterLink.bad_input`` and logged rate-limited; they never raise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import lcm
import numpy as np

from adapter.policy import FilterFigures
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t, velocity_command_t
from lcm_types.fixed_layout import FixedLayout
from lcm_types.tape_layout import TAPE_LAYOUT
from lcm_types.receiving import REJECTED, BadInputLog, DecodingSubscriptions, handle_pending

REPEATED_STATE_FLAG = adapter_status_t.FLAG_REPEATED_STATE
MAX_TAPE_STEPS = command_tape_t.MAX_STEPS


@dataclass(frozen=True)
class RobotStateSample:
    """One robot_state_t as plain values."""

    utime: int  # robot clock, us
    sequence: int
    position: np.ndarray  # (3,) world, m
    velocity_world: np.ndarray  # (3,) m/s
    velocity_body: np.ndarray  # (3,) m/s
    rpy: np.ndarray  # (3,) rad
    omega_body: np.ndarray  # (3,) rad/s
    omega_world: np.ndarray  # (3,) rad/s
    contact_phase: np.ndarray  # (4,)
    command_operator: np.ndarray  # (3,)
    command_total: np.ndarray  # (3,)
    status_ok: bool  # STATUS_OK: walking under the base controller
    lockstep: bool  # the robot waits for this process's answers
    resent: bool  # a lockstep resend of an earlier state

    @property
    def velocity(self) -> np.ndarray:
        """[omega_z world rad/s, v_x body m/s, v_y body m/s], the layout of commands."""
        return np.array([self.omega_world[2], self.velocity_body[0], self.velocity_body[1]])


@dataclass(frozen=True)
class OperatorSample:
    """One velocity_command_t as plain values."""

    utime: int  # operator clock, us (robot clock for a timeline that follows the robot)
    command: np.ndarray  # (3,)
    adaptation_enable: bool
    mlp_finetune: bool
    dmdc_finetune: bool
    estop: bool


@dataclass(frozen=True)
class StatusReport:
    """Everything adapter_status_t carries besides its utime and sequence."""

    answers_sequence: int
    velocity_steady_state: np.ndarray
    velocity_measured: np.ndarray
    error: np.ndarray
    solve_time_ms: float
    tick_time_ms: float
    mlp_gain_norm: float
    dmdc_gain_norm: float
    filters: FilterFigures
    mode: int
    flags: int
    decode_errors: int
    rejected_messages: int
    sequence_gaps: int
    deadline_overruns: int


def _array(values) -> np.ndarray:
    return np.array(values, dtype=float)


STATE_LAYOUT = FixedLayout(robot_state_t)
_STATE_FIELDS = tuple(STATE_LAYOUT.fields[name] for name in (
    "p", "vWorld", "vBody", "rpy", "omegaBody", "omegaWorld", "contact_phase", "command_operator", "command_total"))
_UTIME, _SEQUENCE, _STATUS, _CLOCK_MODE, _FLAGS = (STATE_LAYOUT.fields[name] for name in (
    "utime", "sequence", "status", "clock_mode", "flags"))
# The float fields sit in one run of the flat values: one array of the run, the fields as slices of it.
_FLOAT_RUN = slice(_STATE_FIELDS[0].start, _STATE_FIELDS[-1].stop)
_RUN_FIELDS = tuple(slice(field.start - _FLOAT_RUN.start, field.stop - _FLOAT_RUN.start) for field in _STATE_FIELDS)


def state_from_values(values: tuple) -> RobotStateSample:
    """Plain values of a robot_state_t from its flat value tuple (``STATE_LAYOUT``); the 500 Hz path.

    Its arrays are slices of one array of the message's floats (one conversion instead of nine), the
    values ``decode_state`` gives (tests/test_fixed_layout.py).
    """
    run = np.array(values[_FLOAT_RUN], dtype=float)
    arrays = [run[field] for field in _RUN_FIELDS]
    return RobotStateSample(
        values[_UTIME], values[_SEQUENCE], *arrays, values[_STATUS] == robot_state_t.STATUS_OK,
        values[_CLOCK_MODE] == robot_state_t.CLOCK_LOCKSTEP, bool(values[_FLAGS] & robot_state_t.FLAG_RESENT))


def decode_state(message: robot_state_t) -> RobotStateSample:
    """Plain values of a decoded robot_state_t (the reference for ``state_from_values``)."""
    return RobotStateSample(
        int(message.utime), int(message.sequence), _array(message.p), _array(message.vWorld),
        _array(message.vBody), _array(message.rpy), _array(message.omegaBody), _array(message.omegaWorld),
        _array(message.contact_phase), _array(message.command_operator), _array(message.command_total),
        message.status == robot_state_t.STATUS_OK, message.clock_mode == robot_state_t.CLOCK_LOCKSTEP,
        bool(message.flags & robot_state_t.FLAG_RESENT))


def decode_operator(message: velocity_command_t) -> OperatorSample:
    """Plain values of a decoded velocity_command_t."""
    flags = message.flags
    return OperatorSample(int(message.utime), _array(message.command),
                          bool(flags & velocity_command_t.FLAG_ADAPTATION_ENABLE),
                          bool(flags & velocity_command_t.FLAG_MLP_FINETUNE),
                          bool(flags & velocity_command_t.FLAG_DMDC_FINETUNE),
                          bool(flags & velocity_command_t.FLAG_ESTOP))


def encode_tape(utime: int, sequence: int, answers: RobotStateSample, step_s: float, delta_u: np.ndarray,
                source: int) -> bytes:
    """command_tape_t bytes answering state ``answers``, equal to ``encode_tape_message``'s."""
    return TAPE_LAYOUT.pack(utime, sequence, answers.sequence, answers.utime, step_s, source, _tape_rows(delta_u))


def _tape_rows(delta_u: np.ndarray) -> np.ndarray:
    """delta_u as (steps, 3) floats; ValueError when longer than a tape holds."""
    delta_u = np.asarray(delta_u, dtype=float).reshape(-1, command_tape_t.COMMAND_SIZE)
    if len(delta_u) > MAX_TAPE_STEPS:
        raise ValueError(f"a tape holds at most {MAX_TAPE_STEPS} steps, got {len(delta_u)}")
    return delta_u


def encode_tape_message(utime: int, sequence: int, answers: RobotStateSample, step_s: float, delta_u: np.ndarray,
                        source: int) -> bytes:
    """command_tape_t bytes through the generated class (the reference for ``encode_tape``)."""
    delta_u = _tape_rows(delta_u)
    message = command_tape_t()
    message.utime, message.sequence = int(utime), int(sequence)
    message.answers_sequence, message.answers_utime = answers.sequence, answers.utime
    message.step_s, message.policy = float(step_s), int(source)
    message.num_steps = len(delta_u)
    message.delta_u = delta_u.tolist()
    return message.encode()


def encode_status(utime: int, sequence: int, report: StatusReport) -> bytes:
    """adapter_status_t bytes of one adapter tick."""
    message = adapter_status_t()
    message.utime, message.sequence = int(utime), int(sequence)
    message.answers_sequence = int(report.answers_sequence)
    message.velocity_steady_state = _array(report.velocity_steady_state).tolist()
    message.velocity_measured = _array(report.velocity_measured).tolist()
    message.error = _array(report.error).tolist()
    message.solve_time_ms, message.tick_time_ms = float(report.solve_time_ms), float(report.tick_time_ms)
    message.mlp_gain_norm, message.dmdc_gain_norm = float(report.mlp_gain_norm), float(report.dmdc_gain_norm)
    filters = report.filters
    message.mlp_covariance_trace = float(filters.mlp_covariance_trace)
    message.dmdc_covariance_trace = float(filters.dmdc_covariance_trace)
    message.mlp_weight_norm, message.dmdc_weight_norm = float(filters.mlp_weight_norm), float(filters.dmdc_weight_norm)
    message.mode, message.flags = int(report.mode), int(report.flags)
    message.decode_errors, message.rejected_messages = int(report.decode_errors), int(report.rejected_messages)
    message.sequence_gaps, message.deadline_overruns = int(report.sequence_gaps), int(report.deadline_overruns)
    return message.encode()


class AdapterLink:
    """The adapter process's LCM endpoint."""

    def __init__(self, url: str, on_state: Callable[[RobotStateSample], None],
                 on_operator: Callable[[OperatorSample], None], bad_input: BadInputLog | None = None,
                 lcm_handle: lcm.LCM | None = None):
        self.lcm = lcm_handle if lcm_handle is not None else lcm.LCM(url)
        self.bad_input = bad_input or BadInputLog()
        self._subscriptions = DecodingSubscriptions(self.lcm, self.bad_input)
        self._subscriptions.subscribe_values(channels.ADAPTER_STATE, STATE_LAYOUT, state_from_values, on_state)
        self._subscriptions.subscribe(channels.OPERATOR_COMMAND, velocity_command_t, decode_operator, on_operator)
        self.received = self._subscriptions.received

    def record_rejected_state(self, sample: RobotStateSample, reason: str) -> None:
        """Count a decoded state the adapter would not use (e.g. out of order)."""
        self.bad_input.record(channels.ADAPTER_STATE, f"{REJECTED}_{reason}",
                              f"state {sample.sequence} at {sample.utime} us: {reason}")

    def publish_tape(self, data: bytes) -> None:
        """Send encoded tape bytes on adapter_tape."""
        self.lcm.publish(channels.ADAPTER_TAPE, data)

    def publish_status(self, data: bytes) -> None:
        """Send encoded status bytes on adapter_status."""
        self.lcm.publish(channels.ADAPTER_STATUS, data)

    def handle(self, timeout_s: float = 0.0) -> int:
        """Run the handlers of queued messages, waiting up to ``timeout_s`` for the first."""
        return handle_pending(self.lcm, timeout_s)

    def close(self) -> None:
        """Unsubscribe."""
        self._subscriptions.close()
