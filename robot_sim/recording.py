"""Sampling what the adapter sees, at a fixed rate, from an in-process simulation.

The adapter's MLP observes the command and contact-phase history at 100 Hz and regresses the
estimated [yaw rate, v_x, v_y]; the DMDc fit needs the same signals plus the command perturbation.
One sampler serves the data collection tools and the in-process experiments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.simulation import RobotState

SAMPLE_RATE_HZ = 100.0


@dataclass
class SignalLog:
    """Growing per-sample arrays of one run."""

    time_s: list
    command: list  # total command executed [wz, vx, vy]
    command_operator: list
    contact_phase: list
    velocity: list  # estimated [wz world, vx body, vy body]
    true_velocity: list  # ground truth, same components (for plots and tests, never for the adapter)

    @classmethod
    def empty(cls) -> "SignalLog":
        """A log with no samples."""
        return cls([], [], [], [], [], [])

    def append(self, state: RobotState, true_velocity: np.ndarray | None = None) -> None:
        """Add one sample from a published state."""
        est = state.estimate
        self.time_s.append(state.time_s)
        self.command.append(state.command_total)
        self.command_operator.append(state.command_operator)
        self.contact_phase.append(state.contact_phase)
        self.velocity.append((est.omega_world[2], est.velocity_body[0], est.velocity_body[1]))
        self.true_velocity.append(np.full(3, np.nan) if true_velocity is None else true_velocity)

    def arrays(self) -> dict[str, np.ndarray]:
        """The log as float arrays."""
        return {name: np.asarray(getattr(self, name), dtype=float) for name in
                ("time_s", "command", "command_operator", "contact_phase", "velocity", "true_velocity")}


def true_velocity_components(sim) -> np.ndarray:
    """Ground-truth [wz world, vx body, vy body] of a simulation."""
    truth = sim.ground_truth()
    return np.array([truth.omega_world_rps[2], truth.velocity_body_mps[0], truth.velocity_body_mps[1]])


def ticks_per_sample(control_dt_s: float, rate_hz: float = SAMPLE_RATE_HZ) -> int:
    """Control ticks between samples; the rate must divide the control rate."""
    ratio = 1.0 / (rate_hz * control_dt_s)
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(f"sample rate {rate_hz} Hz does not divide the control rate {1 / control_dt_s} Hz")
    return int(round(ratio))
