"""MJCF of the Mini Cheetah written from the published parameters in a RobotConfig.

The model is generated rather than stored so every number traces back to one config field.
Rotor spin inertia is reflected through the gear ratio into joint armature; rotor masses are
fused into the link that carries each rotor; damping and dry friction are MuJoCo joint terms.
Only feet and trunk collide, with the ground only. The published thigh inertia violates the
triangle inequality (its principal moments 2295, 1791, 408 e-6 kg m^2), so its smallest principal moment is
raised to the sum-limit (408 -> 504 e-6 kg m^2, principal axes kept) by `physical_inertia`.
"""

from __future__ import annotations

import numpy as np

from robot_sim.constants import FRONT_SIGN, JOINT_KINDS, LEG_NAMES, SIDE_SIGN, foot_name, joint_name
from robot_sim.payload import WaterBoxConfig, water_box_mjcf
from robot_sim.robot_config import Inertia6, LinkConfig, RobotConfig

STAND_UP_START_HEIGHT_M = 0.10  # trunk height of the folded resting pose the model starts in


def _vec(values) -> str:
    """Format numbers for an MJCF attribute."""
    return " ".join(f"{float(v):.9g}" for v in values)


def _mirror(link: LinkConfig, side: float, rotate_z_pi: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """CoM and fullinertia of a link for one side; optionally expressed in a frame turned pi about z."""
    com = np.array(link.com_m, dtype=float)
    ixx, iyy, izz, ixy, ixz, iyz = link.inertia
    if rotate_z_pi:  # x -> -x, y -> -y: the products with z change sign
        com = com * np.array([-1.0, -1.0, 1.0])
        ixz, iyz = -ixz, -iyz
    if side < 0:  # mirror through the x-z plane: y -> -y
        com = com * np.array([1.0, -1.0, 1.0])
        ixy, iyz = -ixy, -iyz
    return com, np.array([ixx, iyy, izz, ixy, ixz, iyz])


def physical_inertia(inertia: np.ndarray) -> np.ndarray:
    """The inertia (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) with principal moments raised to obey A + B >= C."""
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments, axes = np.linalg.eigh(matrix)
    largest = moments[2]
    moments[0] = max(moments[0], largest - moments[1])
    fixed = axes @ np.diag(moments) @ axes.T
    return np.array([fixed[0, 0], fixed[1, 1], fixed[2, 2], fixed[0, 1], fixed[0, 2], fixed[1, 2]])


def _inertial(mass: float, com: np.ndarray, inertia: np.ndarray | Inertia6) -> str:
    """An <inertial> element."""
    fixed = physical_inertia(np.asarray(inertia, dtype=float))
    return f'<inertial mass="{mass:.9g}" pos="{_vec(com)}" fullinertia="{_vec(fixed)}"/>'


def _rotor_body(name: str, pos, spin_axis: int, config: RobotConfig) -> str:
    """A jointless body holding one rotor's mass and inertia; fused into its parent."""
    rotor = config.rotor
    diag = [rotor.inertia_transverse] * 3
    diag[spin_axis] = rotor.inertia_spin
    inertia = [*diag, 0.0, 0.0, 0.0]
    return f'<body name="{name}" pos="{_vec(pos)}">{_inertial(rotor.mass_kg, np.zeros(3), inertia)}</body>'


def _armature(config: RobotConfig, kind: str) -> float:
    """Rotor spin inertia reflected to the joint (kg m^2)."""
    gear = getattr(config.actuator, kind).gear_ratio
    return gear**2 * config.rotor.inertia_spin


def _leg_mjcf(config: RobotConfig, leg: int) -> str:
    """The ab/ad, thigh and shank bodies of one leg."""
    g, side, front = config.geometry, SIDE_SIGN[leg], FRONT_SIGN[leg]
    name = LEG_NAMES[leg]
    abad_com, abad_inertia = _mirror(config.abad, side)
    thigh_com, thigh_inertia = _mirror(config.thigh, side, rotate_z_pi=True)
    shank_com, shank_inertia = _mirror(config.shank, side)
    act = config.actuator
    damping, friction = act.joint_damping_nms, act.joint_dry_friction_nm
    joint_common = f'damping="{damping}" frictionloss="{friction}" limited="true"'
    lo_a, hi_a = config.abad_range_rad
    lo_h, hi_h = config.hip_range_rad
    lo_k, hi_k = config.knee_range_rad
    return f"""
    <body name="{name}_abad" pos="{_vec([front * g.abad_x_m, side * g.abad_y_m, 0])}">
      {_inertial(config.abad.mass_kg, abad_com, abad_inertia)}
      <joint name="{joint_name(leg, 'abad')}" axis="1 0 0" range="{lo_a} {hi_a}"
             armature="{_armature(config, 'abad'):.9g}" {joint_common}/>
      {_rotor_body(f"{name}_hip_rotor", [0, side * config.rotor.hip_location_y_m, 0], 1, config)}
      <body name="{name}_thigh" pos="{_vec([0, side * g.abad_link_m, 0])}">
        {_inertial(config.thigh.mass_kg, thigh_com, thigh_inertia)}
        <joint name="{joint_name(leg, 'hip')}" axis="0 -1 0" range="{lo_h} {hi_h}"
               armature="{_armature(config, 'hip'):.9g}" {joint_common}/>
        {_rotor_body(f"{name}_knee_rotor", [0, 0, 0], 1, config)}
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 {-g.thigh_m}" size="0.018"/>
        <body name="{name}_shank" pos="{_vec([0, 0, -g.thigh_m])}">
          {_inertial(config.shank.mass_kg, shank_com, shank_inertia)}
          <joint name="{joint_name(leg, 'knee')}" axis="0 -1 0" range="{lo_k} {hi_k}"
                 armature="{_armature(config, 'knee'):.9g}" {joint_common}/>
          <geom class="visual" type="capsule"
                fromto="0 0 0 0 {side * g.knee_y_offset_m} {-g.shank_m}" size="0.01"/>
          <geom name="{foot_name(leg)}" class="foot" pos="{_vec([0, side * g.knee_y_offset_m, -g.shank_m])}"
                size="{config.foot_radius_m}"/>
          <site name="{foot_name(leg)}" pos="{_vec([0, side * g.knee_y_offset_m, -g.shank_m])}" size="0.005"/>
        </body>
      </body>
    </body>"""


def _actuators(config: RobotConfig) -> str:
    """Torque motors on every joint, clamped at the spine-board limits."""
    lines = []
    for leg in range(len(LEG_NAMES)):
        for kind in JOINT_KINDS:
            limit = getattr(config.actuator, kind).torque_limit_nm
            lines.append(
                f'<motor name="{joint_name(leg, kind)}" joint="{joint_name(leg, kind)}" '
                f'ctrllimited="true" ctrlrange="{-limit} {limit}"/>'
            )
    return "\n    ".join(lines)


def _trunk_rotors(config: RobotConfig) -> str:
    """The four ab/ad rotors, which sit in the trunk."""
    g, x = config.geometry, config.rotor.abad_location_x_m
    return "\n      ".join(
        _rotor_body(f"{LEG_NAMES[leg]}_abad_rotor", [FRONT_SIGN[leg] * x, SIDE_SIGN[leg] * g.abad_y_m, 0], 0, config)
        for leg in range(len(LEG_NAMES))
    )


def build_mjcf(config: RobotConfig, water_box: WaterBoxConfig | None = None) -> str:
    """The complete MJCF document for the robot on flat ground, with the optional water box."""
    body = config.body
    lx, ly, lz = config.body_size_m
    legs = "".join(_leg_mjcf(config, leg) for leg in range(len(LEG_NAMES)))
    payload = water_box_mjcf(water_box, lz / 2) if water_box is not None and water_box.enabled else ""
    mu = config.ground_friction
    # Both geoms of a contact carry the same parameters: MuJoCo mixes the two geoms' values.
    solref = f"{config.contact_solref_time_s} 1"
    solimp = _vec(config.contact_solimp)
    return f"""<mujoco model="mini_cheetah">
  <compiler angle="radian" fusestatic="true" autolimits="true"/>
  <option timestep="{config.physics_dt_s}" integrator="implicitfast" cone="pyramidal"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.3 0.3 0.35 1"/>
    <default class="visual"><geom contype="0" conaffinity="0" group="1" density="0"/></default>
    <default class="foot"><geom type="sphere" contype="1" conaffinity="0" condim="3" friction="{mu} 0.005 0.0001"
      solref="{solref}" solimp="{solimp}" density="0" rgba="0.1 0.1 0.1 1"/></default>
  </default>
  <visual><global offwidth="960" offheight="540"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.7 0.7 0.68" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="0 0 0.05" material="grid" contype="2" conaffinity="1"
          condim="3" friction="{mu} 0.005 0.0001" solref="{solref}" solimp="{solimp}"/>
    <body name="trunk" pos="0 0 {STAND_UP_START_HEIGHT_M}">
      <freejoint name="root"/>
      {_inertial(body.mass_kg, np.array(body.com_m), body.inertia)}
      <geom name="trunk" type="box" size="{_vec([lx / 2, ly / 2, lz / 2])}" contype="1" conaffinity="0"
            condim="3" density="0" solref="{solref}" solimp="{solimp}" rgba="0.55 0.55 0.6 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      {_trunk_rotors(config)}{legs}{payload}
    </body>
  </worldbody>
  <actuator>
    {_actuators(config)}
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
  </sensor>
</mujoco>
"""
