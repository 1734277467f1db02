"""Physical parameters of the simulated Mini Cheetah (published CAD and actuator values).

Defaults are the published numbers (Cheetah-Software `MiniCheetah.h`, see the facts file);
`config/robot.yaml` repeats them so a user can see and change each one. Link inertias are given
for the left legs, as published; right legs are mirrored through the sagittal plane.
"""

from __future__ import annotations

from dataclasses import dataclass

from robot_sim.kinematics import LegGeometry

Vec3 = tuple[float, float, float]
Inertia6 = tuple[float, float, float, float, float, float]  # Ixx, Iyy, Izz, Ixy, Ixz, Iyz (kg m^2)


@dataclass(frozen=True)
class LinkConfig:
    """Mass (kg), centre of mass (m, link frame, left leg) and inertia about the CoM (kg m^2)."""

    mass_kg: float
    com_m: Vec3
    inertia: Inertia6


@dataclass(frozen=True)
class MotorConfig:
    """Motor and drive limits of one joint kind (Mini Cheetah actuator model)."""

    gear_ratio: float
    torque_limit_nm: float  # spine-board clamp at the joint


@dataclass(frozen=True)
class ActuatorConfig:
    """Electrical motor model shared by all twelve actuators."""

    battery_voltage_v: float = 24.0
    motor_kt: float = 0.05  # flux linkage x pole pairs; torque = 1.5 kt i
    motor_resistance_ohm: float = 0.173
    motor_torque_limit_nm: float = 3.0  # at the motor, before the gearbox
    joint_damping_nms: float = 0.01  # viscous, at the joint
    joint_dry_friction_nm: float = 0.2  # Coulomb, at the joint
    abad: MotorConfig = MotorConfig(gear_ratio=6.0, torque_limit_nm=17.0)
    hip: MotorConfig = MotorConfig(gear_ratio=6.0, torque_limit_nm=17.0)
    knee: MotorConfig = MotorConfig(gear_ratio=9.33, torque_limit_nm=26.0)


@dataclass(frozen=True)
class RotorConfig:
    """One rotor: mass (kg) and inertia about its spin axis (z) and the two other axes (kg m^2)."""

    mass_kg: float = 0.055
    inertia_spin: float = 63e-6
    inertia_transverse: float = 33e-6
    abad_location_x_m: float = 0.125  # in the body frame, from the trunk CoM
    hip_location_y_m: float = 0.04  # in the ab/ad frame


@dataclass(frozen=True)
class RobotConfig:
    """The whole robot model: geometry, inertias, actuators, contact."""

    geometry: LegGeometry = LegGeometry()
    body: LinkConfig = LinkConfig(3.3, (0.0, 0.0, 0.0), (0.011253, 0.036203, 0.042673, 0.0, 0.0, 0.0))
    abad: LinkConfig = LinkConfig(0.54, (0.0, 0.036, 0.0), (381e-6, 560e-6, 444e-6, 58e-6, 0.45e-6, 0.95e-6))
    # Published in the hip frame, which Cheetah-Software rotates by pi about z (see model.py).
    thigh: LinkConfig = LinkConfig(0.634, (0.0, 0.016, -0.02), (1983e-6, 2103e-6, 408e-6, 245e-6, 13e-6, 1.5e-6))
    shank: LinkConfig = LinkConfig(0.064, (0.0, 0.0, -0.061), (245e-6, 248e-6, 6e-6, 0.0, 0.0, 0.0))
    rotor: RotorConfig = RotorConfig()
    actuator: ActuatorConfig = ActuatorConfig()
    body_size_m: Vec3 = (0.38, 0.098, 0.10)  # collision box of the trunk
    foot_radius_m: float = 0.02  # sphere, MIT's later URDF uses 0.0202
    ground_friction: float = 0.5  # Coulomb coefficient (Cheetah-Software sim ground)
    abad_range_rad: tuple[float, float] = (-1.5, 1.5)  # spine-board soft stops
    hip_range_rad: tuple[float, float] = (-5.0, 5.0)
    knee_range_rad: tuple[float, float] = (0.12, 2.9)  # no-flip lower bound; folded pose upper bound
    physics_dt_s: float = 0.001
    contact_solref_time_s: float = 0.004  # MuJoCo contact time constant (s), critically damped
    contact_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)  # MuJoCo impedance: nearly hard ground
