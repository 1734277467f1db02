"""The robot side's LCM edge: the only robot module that knows the wire types.

Outgoing: ``encode_state`` turns a ``RobotState`` and the mux's playback into robot_state_t bytes
with one precompiled ``struct`` (``lcm_types.fixed_layout``); ``state_message`` builds the same
message through the generated class and stays as its reference. ``encode_ground_truth`` packs
``GroundTruth`` as ground_truth_t bytes the same way (debug channel only), ``ground_truth_message``
(the generated class) staying as its reference.
Incoming: ``RobotLink`` subscribes to operator commands and adapter tapes, decodes them into the
plain ``OperatorCommand`` and ``CommandTape`` and hands them to callbacks. Tapes are read with
one ``struct`` per tape length (``lcm_types.tape_layout.TAPE_LAYOUT``, ``tape_from_values``); ``decode_tape`` of the
generated class's message stays as their reference. Bad packets are counted
per channel and reason in ``RobotLink.bad_input`` and logged rate-limited; they never raise.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

import lcm
import numpy as np

from lcm_types import channels
from lcm_types.cheetah_lcm import command_tape_t, ground_truth_t, robot_state_t, velocity_command_t
from lcm_types.fixed_layout import FixedLayout
from lcm_types.tape_layout import TAPE_LAYOUT, TapeLayout
from lcm_types.receiving import REJECTED, BadInputLog, DecodingSubscriptions, handle_pending
from robot_sim.command_mux import CommandTape, MuxOutput
from robot_sim.plant import GroundTruth
from robot_sim.simulation import RobotState, RobotStatus

__all__ = ["ClockMode", "CommandTape", "EncodedState", "OperatorCommand", "RobotLink", "STATE_LAYOUT", "TAPE_LAYOUT",
           "TapeLayout", "decode_tape", "encode_state", "encoded_from_message", "tape_from_values",
           "encode_ground_truth", "ground_truth_message", "mark_resent", "state_flags", "state_message", "wire_status"]

STATE_LAYOUT = FixedLayout(robot_state_t)
_FLAGS_INDEX = STATE_LAYOUT.fields["flags"]


class ClockMode(enum.IntEnum):
    """How the robot process paces itself; values are robot_state_t.CLOCK_*."""

    REALTIME = robot_state_t.CLOCK_REAL_TIME
    FAST = robot_state_t.CLOCK_AS_FAST_AS_POSSIBLE
    LOCKSTEP = robot_state_t.CLOCK_LOCKSTEP


_WIRE_STATUS = {
    RobotStatus.OK: robot_state_t.STATUS_OK,
    RobotStatus.STANDING_UP: robot_state_t.STATUS_STANDING_UP,
    RobotStatus.FALLEN: robot_state_t.STATUS_FALLEN,
    RobotStatus.ESTOP: robot_state_t.STATUS_ESTOP,
    RobotStatus.SAFETY_FALLBACK: robot_state_t.STATUS_SAFETY_FALLBACK,
    RobotStatus.OPERATOR_TIMEOUT: robot_state_t.STATUS_OPERATOR_TIMEOUT,
}


def wire_status(status: RobotStatus) -> int:
    """robot_state_t.STATUS_* of a simulation status (the two enums number differently)."""
    return _WIRE_STATUS[status]


@dataclass(frozen=True)
class OperatorCommand:
    """An operator velocity command u with its switches (decoded velocity_command_t)."""

    utime: int  # operator clock when set, us
    sequence: int
    command: np.ndarray  # (3,) [omega_z rad/s, v_x m/s, v_y m/s], heading frame
    flags: int  # velocity_command_t.FLAG_* bits

    @property
    def estop(self) -> bool:
        """Whether the operator pressed the emergency stop."""
        return bool(self.flags & velocity_command_t.FLAG_ESTOP)


def state_flags(playback: MuxOutput, resent: bool = False, overrun: bool = False) -> int:
    """robot_state_t.flags for one published state."""
    flags = 0
    flags |= robot_state_t.FLAG_TAPE_PLAYING if playback.tape_playing else 0
    flags |= robot_state_t.FLAG_TAPE_EXPIRED if playback.tape_expired else 0
    flags |= robot_state_t.FLAG_TAPE_REJECTED if playback.tape_rejected else 0
    flags |= robot_state_t.FLAG_RESENT if resent else 0
    flags |= robot_state_t.FLAG_DEADLINE_OVERRUN if overrun else 0
    return flags


@dataclass
class EncodedState:
    """One published state: its bytes, and the values they were packed from (for a resend)."""

    sequence: int
    utime: int
    values: list
    data: bytes


def encode_state(state: RobotState, utime: int, sequence: int, playback: MuxOutput, clock_mode: ClockMode,
                 flags: int, status: RobotStatus | None = None) -> EncodedState:
    """The robot_state_t bytes of one control tick, equal to ``state_message(...).encode()``."""
    estimate = state.estimate
    values = [int(utime), int(sequence), *estimate.position.tolist(), *estimate.velocity_world.tolist(),
              *estimate.velocity_body.tolist(), *estimate.rpy.tolist(), *estimate.omega_body.tolist(),
              *estimate.omega_world.tolist(), *estimate.quat_wxyz.tolist(), *_floats(state.contact_phase),
              *_floats(state.stance_progress), *_floats(state.command_operator), *_floats(state.command_total),
              int(playback.tape_sequence), int(playback.tape_step),
              wire_status(state.status if status is None else status), int(clock_mode), int(flags)]
    return EncodedState(int(sequence), int(utime), values, STATE_LAYOUT.pack(values))


def encoded_from_message(message: robot_state_t) -> EncodedState:
    """The EncodedState of a generated robot_state_t (tests, tools that build states by field)."""
    values = STATE_LAYOUT.values_of(message)
    return EncodedState(int(message.sequence), int(message.utime), values, STATE_LAYOUT.pack(values))


def _floats(values) -> list[float]:
    """A vector as a list of Python floats."""
    return np.asarray(values, dtype=float).tolist()


def mark_resent(message: EncodedState) -> EncodedState:
    """The same state flagged as a lockstep resend (same sequence and utime)."""
    message.values[_FLAGS_INDEX] |= robot_state_t.FLAG_RESENT
    message.data = STATE_LAYOUT.pack(message.values)
    return message


def state_message(state: RobotState, utime: int, sequence: int, playback: MuxOutput, clock_mode: ClockMode,
                  flags: int, status: RobotStatus | None = None) -> robot_state_t:
    """The robot_state_t of one control tick; ``status`` overrides the simulation's (e-stop)."""
    estimate = state.estimate
    message = robot_state_t()
    message.utime, message.sequence = int(utime), int(sequence)
    message.p = estimate.position.tolist()
    message.vWorld = estimate.velocity_world.tolist()
    message.vBody = estimate.velocity_body.tolist()
    message.rpy = estimate.rpy.tolist()
    message.omegaBody = estimate.omega_body.tolist()
    message.omegaWorld = estimate.omega_world.tolist()
    message.quat = estimate.quat_wxyz.tolist()
    message.contact_phase = np.asarray(state.contact_phase, dtype=float).tolist()
    message.stance_progress = np.asarray(state.stance_progress, dtype=float).tolist()
    message.command_operator = np.asarray(state.command_operator, dtype=float).tolist()
    message.command_total = np.asarray(state.command_total, dtype=float).tolist()
    message.tape_sequence, message.tape_step = int(playback.tape_sequence), int(playback.tape_step)
    message.status = wire_status(state.status if status is None else status)
    message.clock_mode = int(clock_mode)
    message.flags = int(flags)
    return message


def ground_truth_message(truth: GroundTruth, utime: int, sequence: int, disturbance_force_world: np.ndarray,
                         disturbance_torque_world: np.ndarray, gravity_world: np.ndarray) -> ground_truth_t:
    """The ground_truth_t of one control tick (debug channel)."""
    message = ground_truth_t()
    message.utime, message.sequence = int(utime), int(sequence)
    message.position_world = truth.position_m.tolist()
    message.quat = truth.quat_wxyz.tolist()
    message.velocity_world = truth.velocity_world_mps.tolist()
    message.velocity_body = truth.velocity_body_mps.tolist()
    message.angular_velocity_world = truth.omega_world_rps.tolist()
    message.angular_velocity_body = truth.omega_body_rps.tolist()
    message.foot_contact = [bool(contact) for contact in truth.foot_contact]
    message.disturbance_force_world = np.asarray(disturbance_force_world, dtype=float).tolist()
    message.disturbance_torque_world = np.asarray(disturbance_torque_world, dtype=float).tolist()
    message.gravity_world = np.asarray(gravity_world, dtype=float).tolist()
    message.joint_angle = truth.joint_angle_rad.tolist()
    return message


GROUND_TRUTH_LAYOUT = FixedLayout(ground_truth_t)
_GROUND_TRUTH_ORDER = ("utime", "sequence", "position_world", "quat", "velocity_world", "velocity_body",
                       "angular_velocity_world", "angular_velocity_body", "foot_contact", "disturbance_force_world",
                       "disturbance_torque_world", "gravity_world", "joint_angle")
if _GROUND_TRUTH_ORDER != tuple(ground_truth_t.__slots__):
    raise RuntimeError("ground_truth_t changed: update encode_ground_truth (python -m tools.operate.gen_lcm_types)")


def encode_ground_truth(truth: GroundTruth, utime: int, sequence: int, disturbance_force_world: np.ndarray,
                        disturbance_torque_world: np.ndarray, gravity_world: np.ndarray) -> bytes:
    """The ground_truth_t bytes of one control tick in one ``struct`` call, equal to ``ground_truth_message``'s."""
    values = [int(utime), int(sequence), *truth.position_m.tolist(), *truth.quat_wxyz.tolist(),
              *truth.velocity_world_mps.tolist(), *truth.velocity_body_mps.tolist(), *truth.omega_world_rps.tolist(),
              *truth.omega_body_rps.tolist(), *(bool(contact) for contact in truth.foot_contact),
              *_floats(disturbance_force_world), *_floats(disturbance_torque_world), *_floats(gravity_world),
              *np.asarray(truth.joint_angle_rad, dtype=float).ravel().tolist()]
    return GROUND_TRUTH_LAYOUT.pack(values)


def decode_operator(message: velocity_command_t) -> OperatorCommand:
    """Plain operator command of a decoded velocity_command_t."""
    return OperatorCommand(int(message.utime), int(message.sequence), np.array(message.command, dtype=float),
                           int(message.flags))


def decode_tape(message: command_tape_t) -> CommandTape:
    """Plain tape of a decoded command_tape_t (validated later by the command mux)."""
    delta = np.array(message.delta_u, dtype=float).reshape(message.num_steps, command_tape_t.COMMAND_SIZE)
    return CommandTape(int(message.sequence), int(message.answers_sequence), int(message.answers_utime),
                       float(message.step_s), delta, int(message.policy))


def tape_from_values(values: tuple) -> CommandTape:
    """Plain tape of ``TAPE_LAYOUT`` values (validated later by the command mux); equal to ``decode_tape``'s."""
    utime, sequence, answers_sequence, answers_utime, step_s, policy, steps, delta_u = values
    delta = np.array(delta_u, dtype=float).reshape(steps, command_tape_t.COMMAND_SIZE)
    return CommandTape(sequence, answers_sequence, answers_utime, step_s, delta, policy)


class RobotLink:
    """The robot process's LCM endpoint: publishes state, receives operator commands and tapes."""

    def __init__(self, url: str, on_operator: Callable[[OperatorCommand], None],
                 on_tape: Callable[[CommandTape], None], bad_input: BadInputLog | None = None,
                 lcm_handle: lcm.LCM | None = None):
        self.lcm = lcm_handle if lcm_handle is not None else lcm.LCM(url)
        self.bad_input = bad_input or BadInputLog()
        self._subscriptions = DecodingSubscriptions(self.lcm, self.bad_input)
        self._subscriptions.subscribe(channels.OPERATOR_COMMAND, velocity_command_t, decode_operator, on_operator)
        self._subscriptions.subscribe_values(channels.ADAPTER_TAPE, TAPE_LAYOUT, tape_from_values, on_tape)
        self.received = self._subscriptions.received

    def record_rejected_tape(self, tape: CommandTape, reason: str) -> None:
        """Count a decoded tape that the command mux would not play."""
        self.bad_input.record(channels.ADAPTER_TAPE, f"{REJECTED}_{reason}",
                              f"tape {tape.sequence} answering state {tape.answers_sequence}: {reason}")

    def publish_state(self, message: EncodedState) -> None:
        """Send one encoded state on the adapter_state channel."""
        self.lcm.publish(channels.ADAPTER_STATE, message.data)

    def publish_ground_truth(self, message: ground_truth_t | bytes) -> None:
        """Send one ground-truth sample (a message, or its bytes from ``encode_ground_truth``) on its debug channel."""
        self.lcm.publish(channels.GROUND_TRUTH, message if isinstance(message, bytes) else message.encode())

    def handle(self, timeout_s: float = 0.0) -> int:
        """Run the handlers of queued messages, waiting up to ``timeout_s`` for the first."""
        return handle_pending(self.lcm, timeout_s)

    def close(self) -> None:
        """Unsubscribe."""
        self._subscriptions.close()
