"""Mini Cheetah motor model: desired joint torque to produced joint torque, voltage-limited.

The motor driver asks for the current that gives the desired torque; the battery voltage minus
back-EMF limits what current can flow, so torque falls off with joint speed; then the motor torque
and the spine-board clamp limit the result. Joint damping and dry friction are MuJoCo joint terms.
"""

from __future__ import annotations

import numpy as np

from robot_sim.constants import JOINT_KINDS, NUM_LEGS
from robot_sim.robot_config import ActuatorConfig

TORQUE_CONSTANT_FACTOR = 1.5  # three-phase torque = 1.5 kt i
BACK_EMF_FACTOR = 2.0  # back-EMF voltage = 2 kt omega_motor (Cheetah-Software actuator model)


class MotorModel:
    """Turns 12 desired joint torques into produced torques given the joint speeds."""

    def __init__(self, config: ActuatorConfig):
        motors = [getattr(config, kind) for kind in JOINT_KINDS] * NUM_LEGS
        self.gear = np.array([motor.gear_ratio for motor in motors])
        self.joint_limit = np.array([motor.torque_limit_nm for motor in motors])
        self.kt = config.motor_kt
        self.resistance = config.motor_resistance_ohm
        self.voltage = config.battery_voltage_v
        self.motor_limit = config.motor_torque_limit_nm
        self._torque_per_volt = TORQUE_CONSTANT_FACTOR * self.kt / self.resistance
        self._back_emf_per_speed = self.gear * self.kt * BACK_EMF_FACTOR  # V per joint rad/s
        # The motor clamp scaled by the gear, then the joint clamp, is one clamp at the tighter limit.
        self._output_limit = np.minimum(self.gear * self.motor_limit, self.joint_limit)
        self._negative_output_limit = -self._output_limit

    def torque(self, desired_nm: np.ndarray, joint_speed_rps: np.ndarray) -> np.ndarray:
        """Produced joint torques (12,) for desired torques and joint speeds (12,)."""
        torque_per_volt = self._torque_per_volt
        back_emf = joint_speed_rps * self._back_emf_per_speed
        # current i = tau_m / (1.5 kt) asks for voltage i R + bemf, limited by the battery
        voltage = desired_nm / self.gear / torque_per_volt + back_emf
        np.minimum(np.maximum(voltage, -self.voltage, out=voltage), self.voltage, out=voltage)
        produced = torque_per_volt * (voltage - back_emf)
        produced *= self.gear
        np.maximum(produced, self._negative_output_limit, out=produced)
        return np.minimum(produced, self._output_limit, out=produced)
