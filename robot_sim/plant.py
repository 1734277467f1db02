"""The MuJoCo plant: the robot's body, motors and sensors, stepped at the physics rate.

Inside `robot_sim/` this is the only module that touches MuJoCo's model and data: the simulation
steps it, reads sensors (`SensorReadings`, or the raw sensor buffer and encoder views the
compiled estimator reads) and asks it for the fall check's trunk pose and contacts. `GroundTruth`
and `disturbance()` exist for tests, plots and the debug channel; offscreen renderers in `tools/`
take `model` and `data` from here.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robot_sim.actuator import MotorModel
from robot_sim.imu import GravityReference, ImuConfig, quat_multiply, small_rotation
from robot_sim.constants import NUM_LEGS, foot_name, joint_names
from robot_sim.kinematics import inverse_kinematics
from robot_sim.legs_kernel import motor_torque
from robot_sim.model import STAND_UP_START_HEIGHT_M, build_mjcf
from robot_sim.payload import WaterBoxConfig
from robot_sim.robot_config import RobotConfig


@dataclass(frozen=True)
class SensorReadings:
    """What the robot's controller board sees: IMU (body frame) and joint encoders."""

    imu_quat_wxyz: np.ndarray
    gyro_rps: np.ndarray
    accel_mps2: np.ndarray
    joint_angle_rad: np.ndarray  # (4, 3), leg order FR, FL, HR, HL
    joint_speed_rps: np.ndarray  # (4, 3)


@dataclass(frozen=True)
class GroundTruth:
    """True trunk state from the simulator (world frame unless named body)."""

    time_s: float
    position_m: np.ndarray
    quat_wxyz: np.ndarray
    R_wb: np.ndarray
    velocity_world_mps: np.ndarray
    velocity_body_mps: np.ndarray
    omega_world_rps: np.ndarray
    omega_body_rps: np.ndarray
    foot_contact: np.ndarray  # (4,) bool
    trunk_ground_contact: bool
    joint_angle_rad: np.ndarray  # (4, 3), leg order FR, FL, HR, HL; ab/ad, hip, knee


class Plant:
    """MuJoCo model and data of one robot, with its motor model and sensors."""

    def __init__(self, robot: RobotConfig, water_box: WaterBoxConfig | None, imu: ImuConfig,
                 rng: np.random.Generator):
        self.config = robot
        self.imu_config = imu
        self.rng = rng
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(robot, water_box))
        self.data = mujoco.MjData(self.model)
        self.motors = MotorModel(robot.actuator)
        self.dt = self.model.opt.timestep
        self._initial_gravity = self.model.opt.gravity.copy()
        self._lookup_ids()
        self._cache_views()
        self._impulse_steps_left = 0
        self._attitude = GravityReference(imu.attitude_reference_s, self.dt)
        self.noise_bounds = np.repeat([imu.orientation_noise_rad, imu.gyro_noise_rps, imu.accel_noise_mps2], 3)

    def _lookup_ids(self) -> None:
        """Find every address by name once, so nothing indexes qpos by position."""
        model = self.model
        joints = [model.joint(name) for name in joint_names()]
        self.joint_qpos = np.array([j.qposadr[0] for j in joints])
        self.joint_qvel = np.array([j.dofadr[0] for j in joints])
        self.actuator_ids = np.array([model.actuator(name).id for name in joint_names()])
        self._joint_qvel_slice = _as_slice(self.joint_qvel)
        self._actuator_slice = _as_slice(self.actuator_ids)
        root = model.joint("root")
        self.root_qpos, self.root_qvel = root.qposadr[0], root.dofadr[0]
        self.trunk_id = model.body("trunk").id
        self.trunk_geom = model.geom("trunk").id
        self.foot_geoms = np.array([model.geom(foot_name(leg)).id for leg in range(NUM_LEGS)])
        self.sensor_adr = {
            name: model.sensor(name).adr[0] for name in ("imu_quat", "imu_gyro", "imu_accel")
        }
        adr = self.sensor_adr
        self._quat_slice = slice(adr["imu_quat"], adr["imu_quat"] + 4)
        self._gyro_slice = slice(adr["imu_gyro"], adr["imu_gyro"] + 3)
        self._accel_slice = slice(adr["imu_accel"], adr["imu_accel"] + 3)

    def _cache_views(self) -> None:
        """Views into MjData kept for the compiled path (MjData's buffers never move)."""
        data, model = self.data, self.model
        self.joint_speed_view = data.qvel[self._joint_qvel_slice]
        self._joint_qpos_slice = _as_slice(self.joint_qpos)
        self.joint_angle_view = data.qpos[self._joint_qpos_slice]
        self._ctrl_view = data.ctrl[self._actuator_slice]
        self.sensordata_view = data.sensordata
        self.imu_addresses = np.array([self.sensor_adr[name] for name in ("imu_quat", "imu_gyro", "imu_accel")])
        self.trunk_position_view = data.qpos[self.root_qpos:self.root_qpos + 3]
        self.trunk_rotation_view = data.xmat[self.trunk_id].reshape(3, 3)
        self._trunk_geom_z = data.geom_xpos[self.trunk_geom, 2:3]
        # The trunk collides with the ground plane (z = 0) only: no contact is possible while its
        # bounding sphere, grown by the contact margins, stays above the plane.
        ground = model.geom("ground").id
        self._trunk_clearance_m = float(model.geom_rbound[self.trunk_geom] + model.geom_margin[self.trunk_geom]
                                        + model.geom_margin[ground])
        owners = {"joint_speed_view": data.qvel, "joint_angle_view": data.qpos, "_ctrl_view": data.ctrl,
                  "trunk_position_view": data.qpos, "trunk_rotation_view": data.xmat}
        for name, owner in owners.items():
            if not np.shares_memory(getattr(self, name), owner):
                raise ValueError(f"{name} is not a view of MjData (joint or actuator addresses not consecutive); "
                                 f"the compiled path needs consecutive joints and actuators in controller order")
        motors = self.motors
        self._motor_arrays = (motors.gear, motors._back_emf_per_speed, motors._torque_per_volt, motors.voltage,
                              motors._output_limit)

    def step_compiled(self, desired_torque_nm: np.ndarray) -> None:
        """`step` with the motor model in compiled code (same arithmetic)."""
        gear, back_emf, per_volt, voltage, limit = self._motor_arrays
        motor_torque(desired_torque_nm, self.joint_speed_view, gear, back_emf, per_volt, voltage, limit, self._ctrl_view)
        self.step_with_ctrl_set()

    def snapshot(self) -> mujoco.MjData:
        """A copy of the whole physics state (MjData), for `restore`."""
        return copy.copy(self.data)

    def restore(self, snapshot: mujoco.MjData) -> None:
        """Set the physics state to a `snapshot` of this model, in place (the cached views stay valid)."""
        mujoco.mj_copyData(self.data, self.model, snapshot)

    def step_with_ctrl_set(self) -> None:
        """One physics step with ctrl as it stands (`step` and `step_compiled` set it first; the batched path
        writes each robot's motor torques itself)."""
        mujoco.mj_step(self.model, self.data)
        if self._attitude.active:
            self._attitude.step(self.data.sensordata, self._quat_slice)
        if self._impulse_steps_left:
            self._count_down_impulse()

    def _count_down_impulse(self) -> None:
        """One physics step of an applied impulse has passed; remove its force after the last."""
        self._impulse_steps_left -= 1
        if not self._impulse_steps_left:
            self.data.xfrc_applied[self.trunk_id, :3] = 0.0

    def trunk_on_ground(self) -> bool:
        """Whether the trunk touches the ground now (contacts are scanned only when it can)."""
        if self._trunk_geom_z[0] > self._trunk_clearance_m:
            return False
        d = self.data
        ncon = d.ncon
        return bool(ncon) and bool((d.contact.geom[:ncon] == self.trunk_geom).any())

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    def reset_folded(self) -> None:
        """Put the robot at rest on the ground, trunk low, legs folded under the hips; gravity as built."""
        mujoco.mj_resetData(self.model, self.data)
        self.model.opt.gravity[:] = self._initial_gravity  # a gravity disturbance may have changed it
        self._attitude = GravityReference(self.imu_config.attitude_reference_s, self.dt)
        self._impulse_steps_left = 0
        g = self.config.geometry
        foot_z = -(STAND_UP_START_HEIGHT_M - self.config.foot_radius_m)
        lateral = (g.abad_link_m + g.knee_y_offset_m) * np.array([-1.0, 1.0, -1.0, 1.0])
        feet = np.stack([np.zeros(NUM_LEGS), lateral, np.full(NUM_LEGS, foot_z)], axis=1)
        q = inverse_kinematics(g, feet)
        self.data.qpos[self.root_qpos:self.root_qpos + 3] = [0.0, 0.0, STAND_UP_START_HEIGHT_M]
        self.data.qpos[self.root_qpos + 3:self.root_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qpos[self.joint_qpos] = q.ravel()
        mujoco.mj_forward(self.model, self.data)

    def true_yaw(self) -> float:
        """Heading of the trunk (rad), for disturbances defined in the robot's heading frame."""
        R = self.data.xmat[self.trunk_id]
        return math.atan2(R[3], R[0])

    def set_gravity(self, gravity_mps2: np.ndarray) -> None:
        """Set the world gravity vector for the next steps."""
        self.model.opt.gravity[:] = gravity_mps2
        self._attitude.target(self.model.opt.gravity)

    def apply_impulse(self, impulse_ns: np.ndarray, steps: int = 1) -> None:
        """Apply impulse J (N s) through the trunk CoM, spread evenly over the next ``steps`` physics steps."""
        self.data.xfrc_applied[self.trunk_id, :3] = np.asarray(impulse_ns) / (self.dt * steps)
        self._impulse_steps_left = steps

    def step(self, desired_torque_nm: np.ndarray) -> None:
        """One physics step with the motor model between desired (12,) and produced torque."""
        speed = self.data.qvel[self._joint_qvel_slice]
        self.data.ctrl[self._actuator_slice] = self.motors.torque(desired_torque_nm, speed)
        self.step_with_ctrl_set()

    def read_sensors(self) -> SensorReadings:
        """IMU and encoder readings with the configured noise."""
        sd = self.data.sensordata
        noise = self.rng.uniform(-1.0, 1.0, 9) * self.noise_bounds
        quat = quat_multiply(sd[self._quat_slice], small_rotation(noise[0:3]))
        gyro = sd[self._gyro_slice] + noise[3:6]
        accel = sd[self._accel_slice] + noise[6:9]
        q, qd = self.encoders()  # after the IMU draw: the noise stream's order
        return SensorReadings(quat, gyro, accel, q.reshape(NUM_LEGS, 3).copy(), qd.reshape(NUM_LEGS, 3).copy())

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles and speeds (12,) with the configured encoder noise; views of MjData when noiseless."""
        cfg = self.imu_config
        q, qd = self.joint_angle_view, self.joint_speed_view
        if not isinstance(self._joint_qvel_slice, slice) or not isinstance(self._joint_qpos_slice, slice):
            q, qd = self.data.qpos[self.joint_qpos], self.data.qvel[self.joint_qvel]
        if cfg.encoder_angle_noise_rad:
            q = q + self.rng.normal(0.0, cfg.encoder_angle_noise_rad, q.shape)
        if cfg.encoder_speed_noise_rps:
            qd = qd + self.rng.normal(0.0, cfg.encoder_speed_noise_rps, qd.shape)
        return q, qd

    def disturbance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """External trunk force and torque (N, N m, world frame) and gravity (m/s^2) now, for the debug channel."""
        wrench = self.data.xfrc_applied[self.trunk_id]
        return wrench[:3].copy(), wrench[3:].copy(), self.model.opt.gravity.copy()

    def ground_truth(self) -> GroundTruth:
        """True trunk state and contacts, for tests, plots and the debug channel only."""
        d = self.data
        quat = d.qpos[self.root_qpos + 3:self.root_qpos + 7].copy()
        R_wb = d.xmat[self.trunk_id].reshape(3, 3).copy()
        v_world = d.qvel[self.root_qvel:self.root_qvel + 3].copy()
        omega_body = d.qvel[self.root_qvel + 3:self.root_qvel + 6].copy()
        touching = set(d.contact.geom[:d.ncon].ravel().tolist())  # geoms in a contact now (a set: 500 Hz path)
        contacts = np.array([geom in touching for geom in self.foot_geoms.tolist()])
        trunk_contact = self.trunk_geom in touching
        return GroundTruth(
            float(d.time), d.qpos[self.root_qpos:self.root_qpos + 3].copy(), quat, R_wb, v_world,
            R_wb.T @ v_world, R_wb @ omega_body, omega_body, contacts, bool(trunk_contact),
            d.qpos[self.joint_qpos].reshape(NUM_LEGS, 3),
        )


def contacts_reference(plant: Plant) -> tuple[np.ndarray, bool]:
    """Foot and trunk contacts as ``Plant.ground_truth`` first scanned them, pair by pair (its test oracle)."""
    d, contacts, trunk_contact = plant.data, np.zeros(NUM_LEGS, dtype=bool), False
    for geom1, geom2 in zip(d.contact.geom1[:d.ncon], d.contact.geom2[:d.ncon]):
        for geom in (geom1, geom2):
            contacts |= plant.foot_geoms == geom
            trunk_contact |= geom == plant.trunk_geom
    return contacts, bool(trunk_contact)


def _as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are consecutive (cheaper to index with), else the indices."""
    if np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices
