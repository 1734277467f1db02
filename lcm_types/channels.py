"""LCM channel names of the project, one constant each, with the nominal publish rate.

The state channel is ``adapter_state``, not Cheetah-Software's ``state_estimator`` (which carries
its own ``state_estimator_lcmt``), so that a stock robot's traffic and ours can share one LCM
network. Which message type travels on which channel is in ``lcm_types.wire.CHANNEL_MESSAGE_TYPES``.
"""

from __future__ import annotations

# robot -> adapter: cheetah_lcm.robot_state_t, every control tick.
ADAPTER_STATE = "adapter_state"
# operator or scenario -> robot and adapter: cheetah_lcm.velocity_command_t.
OPERATOR_COMMAND = "operator_command"
# adapter -> robot: cheetah_lcm.command_tape_t, one per adapter tick.
ADAPTER_TAPE = "adapter_tape"
# adapter -> monitors and logs: cheetah_lcm.adapter_status_t, one per adapter tick.
ADAPTER_STATUS = "adapter_status"
# simulator -> tests and logs only (debug, off by default; the adapter never reads it).
GROUND_TRUTH = "ground_truth"

ALL_CHANNELS: tuple[str, ...] = (
    ADAPTER_STATE,
    OPERATOR_COMMAND,
    ADAPTER_TAPE,
    ADAPTER_STATUS,
    GROUND_TRUTH,
)

# Nominal publish rates, Hz. Operator commands: one per 20 ms of robot time (the adapter period), so
# 50 Hz at real time; before any robot state arrives, one every 0.1 s of wall time.
NOMINAL_RATE_HZ: dict[str, float] = {
    ADAPTER_STATE: 500.0,
    OPERATOR_COMMAND: 50.0,
    ADAPTER_TAPE: 50.0,
    ADAPTER_STATUS: 50.0,
    GROUND_TRUTH: 500.0,
}
