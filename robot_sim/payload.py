"""The box of water on the robot's back, as an equivalent mechanical sloshing model.

Water in a rectangular tank of length L (along the excitation) filled to depth h sloshes, in its
first mode, like a mass m1 on a spring, with the rest of the water moving rigidly with the tank
(the standard pendulum/spring equivalent of Abramson, NASA SP-106, and Ibrahim, "Liquid
Sloshing Dynamics", 2005):

    omega1^2 = (pi g / L) tanh(pi h / L)
    m1 / m_water = 8 tanh(pi h / L) / (pi^3 h / L)

Both are computed from the box dimensions for the x and y directions. The simulation carries one
sloshing mass on two nested slide joints (x then y); its mass is the mean of the two directions'
m1 and each joint gets the stiffness that gives that direction's frequency, k = m1 omega1^2, and
the damping c = 2 zeta m1 omega1. Water in a plain plastic box damps lightly (zeta of a few
percent); the default 0.03 also covers wall friction of a real container.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_sim.constants import GRAVITY_MPS2

WATER_DENSITY_KG_M3 = 1000.0
LITRE_M3 = 1e-3


@dataclass(frozen=True)
class WaterBoxConfig:
    """Box of water strapped on the trunk's top plate."""

    enabled: bool = False
    inner_length_m: float = 0.22  # along body x
    inner_width_m: float = 0.15  # along body y
    fill_depth_m: float = 0.06
    wall_height_m: float = 0.10
    container_mass_kg: float = 0.3
    damping_ratio: float = 0.03  # of the first sloshing mode


@dataclass(frozen=True)
class SloshMode:
    """First sloshing mode along one axis."""

    frequency_hz: float
    mass_fraction: float


def slosh_mode(length_m: float, depth_m: float) -> SloshMode:
    """First-mode frequency and participating mass fraction for a rectangular tank."""
    if length_m <= 0 or depth_m <= 0:
        raise ValueError(f"tank length ({length_m} m) and fill depth ({depth_m} m) must be positive")
    ratio = math.pi * depth_m / length_m
    omega_sq = math.pi * GRAVITY_MPS2 / length_m * math.tanh(ratio)
    fraction = 8.0 * math.tanh(ratio) / (math.pi**2 * ratio)
    return SloshMode(math.sqrt(omega_sq) / (2 * math.pi), fraction)


@dataclass(frozen=True)
class SloshModel:
    """Derived numbers of the equivalent model, as simulated."""

    water_mass_kg: float
    slosh_mass_kg: float
    stiffness_x_npm: float
    stiffness_y_npm: float
    damping_x_nspm: float
    damping_y_nspm: float
    mode_x: SloshMode
    mode_y: SloshMode


def slosh_model(config: WaterBoxConfig) -> SloshModel:
    """Spring-mass-damper numbers for the box in ``config``."""
    water = WATER_DENSITY_KG_M3 * config.inner_length_m * config.inner_width_m * config.fill_depth_m
    mode_x = slosh_mode(config.inner_length_m, config.fill_depth_m)
    mode_y = slosh_mode(config.inner_width_m, config.fill_depth_m)
    slosh_mass = water * 0.5 * (mode_x.mass_fraction + mode_y.mass_fraction)
    wx, wy = (2 * math.pi * m.frequency_hz for m in (mode_x, mode_y))
    zeta = config.damping_ratio
    return SloshModel(
        water, slosh_mass, slosh_mass * wx**2, slosh_mass * wy**2,
        2 * zeta * slosh_mass * wx, 2 * zeta * slosh_mass * wy, mode_x, mode_y,
    )


def water_box_mjcf(config: WaterBoxConfig, trunk_top_z_m: float) -> str:
    """MJCF bodies of the box: a welded container with the still water, and the sloshing mass."""
    model = slosh_model(config)
    still_mass = config.container_mass_kg + model.water_mass_kg - model.slosh_mass_kg
    lx, ly = config.inner_length_m / 2, config.inner_width_m / 2
    water_z = trunk_top_z_m + config.fill_depth_m / 2
    wall_z = trunk_top_z_m + config.wall_height_m / 2
    return f"""
      <body name="water_box" pos="0 0 0">
        <inertial mass="{still_mass:.6g}" pos="0 0 {water_z:.6g}" diaginertia="{_box_inertia(still_mass, lx, ly, config.fill_depth_m / 2)}"/>
        <geom class="visual" type="box" pos="0 0 {wall_z:.6g}" size="{lx:.4g} {ly:.4g} {config.wall_height_m / 2:.4g}"
              rgba="0.7 0.8 0.95 0.35"/>
        <body name="slosh_mass" pos="0 0 {water_z:.6g}">
          <joint name="slosh_x" type="slide" axis="1 0 0" stiffness="{model.stiffness_x_npm:.6g}"
                 damping="{model.damping_x_nspm:.6g}" range="{-lx:.4g} {lx:.4g}" limited="true"/>
          <joint name="slosh_y" type="slide" axis="0 1 0" stiffness="{model.stiffness_y_npm:.6g}"
                 damping="{model.damping_y_nspm:.6g}" range="{-ly:.4g} {ly:.4g}" limited="true"/>
          <inertial mass="{model.slosh_mass_kg:.6g}" pos="0 0 0" diaginertia="1e-5 1e-5 1e-5"/>
          <geom class="visual" type="sphere" size="0.03" rgba="0.2 0.4 0.9 0.8"/>
        </body>
      </body>"""


def _box_inertia(mass: float, half_x: float, half_y: float, half_z: float) -> str:
    """Diagonal inertia of a solid box, formatted for MJCF."""
    ixx = mass * (half_y**2 + half_z**2) / 3
    iyy = mass * (half_x**2 + half_z**2) / 3
    izz = mass * (half_x**2 + half_y**2) / 3
    return f"{ixx:.6g} {iyy:.6g} {izz:.6g}"
