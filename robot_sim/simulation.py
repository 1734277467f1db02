"""The simulated robot, in process: plant, estimator, gait, convex MPC and leg control, one tick a call.

`build_simulation(scenario, seed)` wires the parts; `Simulation.reset()` stands the robot up from
rest; `Simulation.step(command, delta_u)` advances one control tick (2 ms, two physics steps) and
returns what the robot publishes; `begin_step` and `finish_step` are its two halves (the state is
known before the physics runs). Same scenario and seed give the same trajectory.
`Simulation.estop()` latches a damped stand-down (zero leg forces, joint damping only, status ESTOP)
until the next `reset()`; an e-stopped robot sitting down is not a fall, tipping beyond the fall
limit on roll or pitch still is.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np

from robot_sim.constants import NUM_LEGS
from robot_sim.disturbances import DisturbanceSchedule
from robot_sim.estimator import StateEstimate, StateEstimator
from robot_sim.estimator_kernel import CompiledEstimator
from robot_sim.kinematics import contact_point, foot_position_and_jacobian, shank_angular_velocity
from robot_sim.leg_control import LegCommand, leg_torques
from robot_sim.locomotion import ConvexMpcLocomotion
from robot_sim.orientation import quat_to_rotation
from robot_sim.plant import GroundTruth, Plant
from robot_sim.scenario import ScenarioConfig
from robot_sim.standup import StandUp, fall_reason

BACKENDS = ("compiled", "reference")  # compiled kernels, or the numpy oracle they are tested against
STAND_UP_CONTACT_PHASE = 0.5  # all feet fully trusted while standing
_STAND_UP_PHASES = np.full(NUM_LEGS, STAND_UP_CONTACT_PHASE)
_NO_DELTA = np.zeros(3)
for _constant in (_STAND_UP_PHASES, _NO_DELTA):
    _constant.flags.writeable = False


class RobotStatus(enum.IntEnum):
    """What the robot is doing (the wire numbers these differently: `lcm_bridge.wire_status` maps them)."""

    OK = 0
    STANDING_UP = 1
    FALLEN = 2
    ESTOP = 3
    SAFETY_FALLBACK = 4  # set by the robot loops (robot_sim/safety.py), never by the simulation
    OPERATOR_TIMEOUT = 5  # set by the real-time robot loop (robot_sim/operator_watchdog.py), never by the simulation


@dataclass(frozen=True)
class RobotState:
    """What the robot publishes each control tick (no ground truth)."""

    time_s: float  # locomotion time, 0 when trotting starts
    estimate: StateEstimate
    contact_phase: np.ndarray  # (4,) paper's phase variable, 0 mid-swing, 0.5 mid-stance
    stance_progress: np.ndarray  # (4,) 0..1 in stance, 0 in swing
    command_operator: np.ndarray  # (3,) [wz rad/s, vx m/s, vy m/s]
    command_total: np.ndarray  # (3,) operator command plus the adapter's delta
    status: RobotStatus
    fall_reason: str | None = None


def _check_rate(period_s: float, physics_dt_s: float, name: str) -> int:
    """Whole number of physics steps in a period, or ValueError naming both."""
    ratio = period_s / physics_dt_s
    if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"{name} period {period_s} s is not a whole number of physics steps of {physics_dt_s} s")
    return int(round(ratio))


class Simulation:
    """One simulated Mini Cheetah with its on-board software."""

    def __init__(self, scenario: ScenarioConfig, seed: int, backend: str = "compiled"):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.scenario = scenario
        self.seed = seed
        self.backend = backend
        robot = scenario.robot
        self.control_dt = scenario.control_dt_s
        self.physics_per_tick = _check_rate(self.control_dt, robot.physics_dt_s, "control")
        _check_rate(scenario.estimator.dt_s, robot.physics_dt_s, "estimator")
        if abs(scenario.estimator.dt_s - self.control_dt) > 1e-12:
            raise ValueError(f"estimator period {scenario.estimator.dt_s} s must equal the control period "
                             f"{self.control_dt} s (the estimator runs once per control tick)")
        self.rng = np.random.default_rng(seed)
        water_box = scenario.disturbances.water_box
        self.plant = Plant(robot, water_box, scenario.imu, self.rng)
        self.geometry = robot.geometry
        self.hip_positions = robot.geometry.hip_positions()
        self.foot_radius = robot.foot_radius_m
        self.estimator = StateEstimator(scenario.estimator)
        self.locomotion = ConvexMpcLocomotion(scenario.locomotion, robot.geometry, self.control_dt)
        self.stand_up = StandUp(scenario.stand_up, robot.geometry, self.control_dt)
        self.disturbances = DisturbanceSchedule(scenario.disturbances, robot.physics_dt_s)
        self.compiled = CompiledEstimator(self.estimator.kf, robot.geometry, self.hip_positions, self.foot_radius)
        self._torque = np.zeros(3 * NUM_LEGS)
        self._estop_command = LegCommand.zeros()
        self._estop_command.kd_joint[:] = scenario.safety.estop_joint_damping_nms
        # e-stopped: sitting down is expected, so only tipping over beyond the fall limit counts
        self._estop_fall = dataclasses.replace(scenario.fall, min_trunk_height_m=-math.inf)
        self.estopped = False
        self._begin = self._begin_compiled if backend == "compiled" else self._begin_reference
        # (state, torque or None, locomotion arguments or None) of a begun tick, None once finished
        self._pending: tuple | None = None
        self._plant_step = self.plant.step_compiled if backend == "compiled" else self.plant.step
        self.state: RobotState | None = None

    # ---- episode ---------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> RobotState:
        """Robot at rest on the ground, stood up; returns the state at locomotion time 0.

        With ``seed`` the simulation is re-seeded, so one instance runs episode after episode exactly
        as new instances built with those seeds would (tests/test_batch.py).
        """
        self.begin_episode(seed)
        while not self.stand_up.done:
            self.stand_up_tick()
        return self.start_locomotion(self.state.estimate)

    def begin_episode(self, seed: int | None = None) -> None:
        """The first part of `reset`: re-seed, robot folded at rest, estimator and schedules restarted."""
        if seed is not None:
            self.seed = seed
        self.rng = np.random.default_rng(self.seed)
        self.plant.rng = self.rng
        self.plant.reset_folded()
        truth = self.plant.ground_truth()
        self.estimator.reset(truth.position_m * np.array([0.0, 0.0, 1.0]))
        self.compiled.reset()
        self.stand_up.reset(None)
        self.disturbances.reset()
        self.locomotion_start_s = None
        self.fall = None
        self.estopped = False

    def stand_up_tick(self) -> RobotState:
        """One control tick of the stand-up (`reset` runs them until the stand-up is done)."""
        self._begin(_NO_DELTA, _NO_DELTA, standing_up=True)
        return self.finish_step()

    def start_locomotion(self, estimate: StateEstimate) -> RobotState:
        """The last part of `reset`: trotting starts from ``estimate``; returns the state at locomotion time 0."""
        zero = np.zeros(3)
        self.locomotion.reset(estimate.position, float(estimate.rpy[2]))
        self.locomotion_start_s = self.plant.time
        self.state = self._publish(estimate, zero, zero, RobotStatus.OK)
        return self.state

    @property
    def time_s(self) -> float:
        """Locomotion time (s), 0 when trotting starts."""
        start = self.locomotion_start_s
        return 0.0 if start is None else self.plant.time - start

    def step(self, command: np.ndarray, delta_u: np.ndarray | None = None) -> RobotState:
        """Advance one control tick with operator command [wz, vx, vy] and an optional adapter delta."""
        self.begin_step(command, delta_u)
        return self.finish_step()

    def begin_step(self, command: np.ndarray, delta_u: np.ndarray | None = None) -> RobotState:
        """The first half of `step`, sensing and the estimate: returns the state the tick publishes, final unless
        its physics ends in a fall (`finish_step` returns it FALLEN). A lockstep robot sends it before `finish_step`."""
        command = np.asarray(command, dtype=float)
        delta = _NO_DELTA if delta_u is None else np.asarray(delta_u, dtype=float)
        if command.shape != (3,) or delta.shape != (3,) or not math.isfinite(sum(command.tolist() + delta.tolist())):
            raise ValueError(f"command and delta_u must be 3 finite numbers [wz rad/s, vx m/s, vy m/s], got "
                             f"{command.tolist()} and {delta.tolist()}; the robot keeps its last state")
        if self.fall is not None:
            self._pending = None
            return self.state
        return self._begin(command, delta, standing_up=False)

    def finish_step(self) -> RobotState:
        """The second half of the tick `begin_step` began: control, physics, the fall check; returns its state."""
        if self._pending is None:  # fallen before the tick: nothing runs
            return self.state
        state, torque, controls = self._pending
        self._pending = None
        if controls is not None:  # compiled: the locomotion writes the tick's torque (the last part of the control)
            torque = self._torque
            self.locomotion.step_compiled(*controls, torque)
        self._physics(torque)
        if self.fall is not None:
            state = dataclasses.replace(state, status=RobotStatus.FALLEN, fall_reason=self.fall)
        self.state = state
        return state

    def estop(self) -> None:
        """Latch the damped stand-down: from the next tick the legs only damp their joints, status ESTOP."""
        self.estopped = True

    def ground_truth(self) -> GroundTruth:
        """True state, for tests and plots only."""
        return self.plant.ground_truth()

    # ---- one control tick, up to the physics (finish_step runs the rest) --------------------
    def _begin_reference(self, command: np.ndarray, delta: np.ndarray, standing_up: bool) -> RobotState:
        """Sense, estimate and control for one control period (numpy reference); the torque waits in _pending."""
        sensors = self.plant.read_sensors()
        q, qd = sensors.joint_angle_rad, sensors.joint_speed_rps
        foot_leg, jacobian = foot_position_and_jacobian(self.geometry, q)
        foot_vel = np.matmul(jacobian, qd[:, :, None])[:, :, 0]
        foot_rel_body = self.hip_positions + foot_leg
        phase = _STAND_UP_PHASES if standing_up or self.estopped else self.locomotion.gait.stance_progress()
        down_body = -quat_to_rotation(sensors.imu_quat_wxyz)[2]  # world -z in the body frame
        contact_rel, contact_vel = contact_point(foot_rel_body, foot_vel, shank_angular_velocity(q, qd), down_body,
                                                 self.foot_radius)
        estimate = self.estimator.update(sensors.imu_quat_wxyz, sensors.gyro_rps, sensors.accel_mps2,
                                         contact_rel, contact_vel, phase)
        total = command + delta
        if standing_up:
            leg_command = self.stand_up.step(foot_leg)
            state = self._publish(estimate, command, total, RobotStatus.STANDING_UP, phase)
        elif self.estopped:
            leg_command = self._estop_command
            state = self._publish(estimate, command, _NO_DELTA + command, RobotStatus.ESTOP, phase)
        else:
            state = self._publish(estimate, command, total, RobotStatus.OK, phase)
            leg_command = self.locomotion.step(estimate, foot_rel_body, total)
        torque = leg_torques(leg_command, q, qd, foot_leg, foot_vel, jacobian).ravel()
        self._pending = (state, torque, None)
        return state

    def _begin_compiled(self, command: np.ndarray, delta: np.ndarray, standing_up: bool) -> RobotState:
        """`_begin_reference` with the estimator tick and the leg side in compiled code (same arithmetic); walking,
        the locomotion step (MPC and legs) is left to finish_step, which runs it first."""
        noise = self.rng.uniform(-1.0, 1.0, 9)
        q, qd = self.plant.encoders()
        phase = _STAND_UP_PHASES if standing_up or self.estopped else self.locomotion.gait.stance_progress()
        compiled = self.compiled
        estimate = compiled.update(self.plant.sensordata_view, self.plant.imu_addresses, noise, self.plant.noise_bounds,
                                   q, qd, phase)
        total = command + delta
        if standing_up or self.estopped:
            legs = compiled.legs
            foot_leg, foot_vel, jacobian = legs[:, 0:3], legs[:, 3:6], legs[:, 9:18].reshape(NUM_LEGS, 3, 3)
            if standing_up:
                leg_command = self.stand_up.step(foot_leg.copy())
                state = self._publish(estimate, command, total, RobotStatus.STANDING_UP, phase)
            else:
                leg_command = self._estop_command
                state = self._publish(estimate, command, _NO_DELTA + command, RobotStatus.ESTOP, phase)
            torque = leg_torques(leg_command, q.reshape(NUM_LEGS, 3), qd.reshape(NUM_LEGS, 3), foot_leg, foot_vel,
                                 jacobian).ravel()
            self._pending = (state, torque, None)
        else:
            state = self._publish(estimate, command, total, RobotStatus.OK, phase)
            self._pending = (state, None, (estimate, compiled.legs, total, qd))
        return state

    def _physics(self, torque: np.ndarray) -> None:
        """The physics steps of one control tick, with the disturbances due in them."""
        plant = self.plant
        disturbed = self.locomotion_start_s is not None and self.disturbances.active
        for _ in range(self.physics_per_tick):
            if disturbed:
                t = plant.time - self.locomotion_start_s
                gravity = self.disturbances.gravity(t)
                if gravity is not None:
                    plant.set_gravity(gravity)
                due = self.disturbances.event_due(t, plant.true_yaw())
                if due is not None:
                    plant.apply_impulse(*due)
            self._plant_step(torque)
        if self.locomotion_start_s is not None:
            self._check_fall()

    def _check_fall(self) -> None:
        """Stop the episode when the trunk state says the robot has fallen."""
        plant = self.plant
        config, on_ground = (self._estop_fall, False) if self.estopped else (self.scenario.fall,
                                                                             plant.trunk_on_ground())
        reason = fall_reason(config, plant.trunk_position_view, plant.trunk_rotation_view, on_ground)
        if reason is not None and self.fall is None:
            self.fall = reason

    def _publish(self, estimate: StateEstimate, command: np.ndarray, total: np.ndarray, status: RobotStatus,
                 stance: np.ndarray | None = None) -> RobotState:
        """The published state of this tick."""
        gait = self.locomotion.gait
        if self.fall is not None:
            status = RobotStatus.FALLEN
        # total is a fresh array of this tick; command may be the caller's, so it is copied.
        return RobotState(self.time_s, estimate, gait.contact_phase(), gait.stance_progress() if stance is None
                          else stance, command.copy(), total, status, self.fall)

    @property
    def fallen(self) -> bool:
        """Whether the episode ended in a fall."""
        return self.fall is not None


def build_simulation(scenario: ScenarioConfig | None = None, seed: int = 0, backend: str = "compiled") -> Simulation:
    """A simulation from a scenario (defaults if None) and a seed; backend "reference" is the numpy oracle."""
    return Simulation(scenario or ScenarioConfig(), seed, backend)
