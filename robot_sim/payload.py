"""The box of water on the robot's back, as an equivalent mechanical sloshing model.

Water in a rectangular tank of length L (along the excitation) filled to depth h sloshes, in its
first mode, like a mass m1 on a spring, with the rest of the water moving rigidly with the tank:
the equivalent spring-mass (or pendulum) model of the first sloshing mode of linear potential-flow
theory, as given for rectangular tanks in Abramson (ed.), "The Dynamic Behavior of Liquids in
Moving Containers", NASA SP-106, 1966, and Ibrahim, "Liquid Sloshing Dynamics", Cambridge, 2005:

    omega1^2 = (pi g / L) tanh(pi h / L)
    m1 / m_water = 8 tanh(pi h / L) / (pi^3 h / L)

Both are computed from the box dimensions for the x and y directions. The simulation carries one
sloshing mass on two nested slide joints (x then y), each with the stiffness k = m1 omega1^2 that
gives its direction's frequency and the damping c = 2 zeta m1 omega1. One mass cannot carry both
directions' m1, so it carries the lateral (y) one: the paper's Figure 7 pushes the robot
sideways. Along x the sloshing mass is then off by the ratio of the two fractions
(``SloshModel.x_mass_error``); a shallow fill keeps the two close. The mass sits at the still
water's centroid (the equivalent model's mass sits near it at these depths; the height is not
modelled further).

Damping: water in a smooth tank without baffles damps its first mode lightly; the viscous
dissipation happens in the Stokes boundary layers of thickness delta = sqrt(2 nu / omega) on the
walls and bottom, so the damping ratio is of the order of delta over the tank's depth and
half-width, a fraction of a percent to about a percent for tanks of a few tens of centimetres
(the damping chapters of both references). ``stokes_layer_m`` gives delta for a box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robot_sim.constants import GRAVITY_MPS2

WATER_DENSITY_KG_M3 = 1000.0
WATER_KINEMATIC_VISCOSITY_M2PS = 1.0e-6  # at 20 degrees C


@dataclass(frozen=True)
class WaterBoxConfig:
    """Box of water strapped on the trunk's top plate."""

    enabled: bool = False
    inner_length_m: float = 0.24  # along body x
    inner_width_m: float = 0.13  # along body y
    fill_depth_m: float = 0.085
    wall_height_m: float = 0.11
    container_mass_kg: float = 0.3  # 2 mm polypropylene walls and bottom (0.2 kg), lid and straps
    damping_ratio: float = 0.005  # of the first sloshing mode, both directions

    def __post_init__(self):
        sizes = {"inner_length_m": self.inner_length_m, "inner_width_m": self.inner_width_m,
                 "fill_depth_m": self.fill_depth_m, "wall_height_m": self.wall_height_m}
        bad = {name: value for name, value in sizes.items() if not value > 0}
        if bad:
            raise ValueError(f"water box sizes must be positive, got {bad}")
        if self.fill_depth_m > self.wall_height_m:
            raise ValueError(f"water box fill_depth_m {self.fill_depth_m} m is above its wall_height_m "
                             f"{self.wall_height_m} m: lower the fill or raise the walls")
        if self.container_mass_kg < 0 or not 0 <= self.damping_ratio < 1:
            raise ValueError(f"water box container_mass_kg {self.container_mass_kg} must be >= 0 and "
                             f"damping_ratio {self.damping_ratio} in [0, 1)")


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

    @property
    def x_mass_error(self) -> float:
        """Simulated over theoretical sloshing mass along x (the simulated mass is the lateral one)."""
        return self.mode_y.mass_fraction / self.mode_x.mass_fraction


def slosh_model(config: WaterBoxConfig) -> SloshModel:
    """Spring-mass-damper numbers for the box in ``config``."""
    water = WATER_DENSITY_KG_M3 * config.inner_length_m * config.inner_width_m * config.fill_depth_m
    mode_x = slosh_mode(config.inner_length_m, config.fill_depth_m)
    mode_y = slosh_mode(config.inner_width_m, config.fill_depth_m)
    slosh_mass = water * mode_y.mass_fraction  # the lateral mode's: see the module docstring
    wx, wy = (2 * math.pi * m.frequency_hz for m in (mode_x, mode_y))
    zeta = config.damping_ratio
    return SloshModel(
        water, slosh_mass, slosh_mass * wx**2, slosh_mass * wy**2,
        2 * zeta * slosh_mass * wx, 2 * zeta * slosh_mass * wy, mode_x, mode_y,
    )


def stokes_layer_m(frequency_hz: float) -> float:
    """Thickness sqrt(2 nu / omega) of the oscillating viscous boundary layer of water at ``frequency_hz``."""
    return math.sqrt(2 * WATER_KINEMATIC_VISCOSITY_M2PS / (2 * math.pi * frequency_hz))


def payload_mass_kg(config: WaterBoxConfig) -> float:
    """Water plus container."""
    return slosh_model(config).water_mass_kg + config.container_mass_kg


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


def box_alone_mjcf(config: WaterBoxConfig) -> str:
    """A model of the box alone, fixed to the world, without gravity: free sloshing of the equivalent model."""
    return f"""<mujoco model="water_box_alone">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="visual"><geom contype="0" conaffinity="0" group="1" density="0"/></default>
  </default>
  <worldbody>{water_box_mjcf(config, 0.0)}
  </worldbody>
</mujoco>"""
