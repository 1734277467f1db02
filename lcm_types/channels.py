"""LCM channel names of the project, one constant each, with the nominal publish rate.

Names follow the Mini Cheetah software where it has one (``state_estimator``). Which message
type travels on which channel is in ``lcm_types.wire.CHANNEL_MESSAGE_TYPES``.
"""

from __future__ import annotations

# robot -> adapter: cheetah_lcm.robot_state_t, every control tick.
STATE_ESTIMATOR = "state_estimator"
# operator or scenario -> robot and adapter: cheetah_lcm.velocity_command_t.
OPERATOR_COMMAND = "operator_command"
# adapter -> robot: cheetah_lcm.command_tape_t, one per adapter tick.
ADAPTER_TAPE = "adapter_tape"
# adapter -> monitors and logs: cheetah_lcm.adapter_status_t, one per adapter tick.
ADAPTER_STATUS = "adapter_status"
# simulator -> tests and logs only (debug, off by default; the adapter never reads it).
GROUND_TRUTH = "ground_truth"

ALL_CHANNELS: tuple[str, ...] = (
    STATE_ESTIMATOR,
    OPERATOR_COMMAND,
    ADAPTER_TAPE,
    ADAPTER_STATUS,
    GROUND_TRUTH,
)

# Nominal publish rates, Hz (operator commands are sent on change and at least this often).
NOMINAL_RATE_HZ: dict[str, float] = {
    STATE_ESTIMATOR: 500.0,
    OPERATOR_COMMAND: 10.0,
    ADAPTER_TAPE: 50.0,
    ADAPTER_STATUS: 50.0,
    GROUND_TRUTH: 500.0,
}
