"""Timing of the robot process loop: section ``robot_process`` of a link profile (``common.link_profile``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.timing import ADAPTER_PERIOD_S
from robot_sim.command_mux import CommandMuxConfig


@dataclass(frozen=True)
class RobotLoopConfig:
    """Timing of the robot process loop (section ``robot_process`` of a link profile)."""

    adapter_period_s: float = ADAPTER_PERIOD_S  # the adapter answers one state per period: lockstep points
    lockstep_timeout_s: float = 0.1  # wait for an answer before resending the state
    # Lockstep only: poll without blocking this long before sleeping in select. Sleeping for every
    # answer costs this VM more than the poll (two-process lockstep 1.9x -> 2.5x real time when
    # the host is idle, no gain when it is loaded); 0 always sleeps.
    lockstep_poll_s: float = 0.001
    lockstep_resends: int = 3  # resends of one state before counting a miss
    max_consecutive_misses: int = 3  # then the adapter is taken as gone until a tape arrives
    startup_wait_s: float = 30.0  # lockstep: how long the first state waits for the adapter
    max_catch_up_ticks: int = 10  # realtime: deadlines given up beyond this lag
    receive_buffer_bytes: int = 2_097_152  # LCM recv_buf_size when running faster than real time
    report_every_s: float = 2.0  # robot time between progress lines (0: none)
    command_mux: CommandMuxConfig = field(default_factory=CommandMuxConfig)
