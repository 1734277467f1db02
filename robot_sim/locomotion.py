"""Convex MPC locomotion: velocity command to MPC reference, stance forces and swing feet.

Mirrors the Mini Cheetah's ConvexMPCLocomotion split into parts: the gait clock (gait.py),
footholds and swing paths (swing.py), the force QP (cmpc.py). This class only wires them and
turns their outputs into a LegCommand for the leg controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot_sim.cmpc import ConvexMpc, ConvexMpcConfig, MpcProblem
from robot_sim.cmpc_condensed import CondensedConvexMpc
from robot_sim.constants import GRAVITY_MPS2, NUM_LEGS
from robot_sim.gait import GaitConfig, OffsetDurationGait
from robot_sim.kinematics import LegGeometry
from robot_sim.leg_control import LegCommand
from robot_sim.legs_kernel import leg_command_torques
from robot_sim.swing import FootholdConfig, FootholdPlanner, SwingShape, swing_path, swing_shape


@dataclass(frozen=True, slots=True)
class _TickSchedule:
    """Everything of one gait tick that depends only on the gait schedule (read-only arrays)."""

    stance: np.ndarray  # (4,) bool
    stance_column: np.ndarray  # (4, 1) bool, for choosing rows
    swing_remaining_s: np.ndarray  # (4,) swing time left; a full swing for stance legs
    swing_shape: SwingShape
    kp_cartesian: np.ndarray  # (4, 3)
    kd_cartesian: np.ndarray  # (4, 3)
    kd_joint: np.ndarray  # (4, 3)
    shape_table: np.ndarray  # (5, 4) the swing shape's rows, for the compiled leg side


@dataclass(frozen=True)
class LocomotionConfig:
    """Locomotion settings of the Mini Cheetah convex MPC controller."""

    body_height_m: float = 0.29
    command_filter_gain: float = 0.1  # per control tick: v_des += gain (v_cmd - v_des)
    position_error_clamp_m: float = 0.1  # MPC start point within this of the estimate
    swing_kp_npm: tuple[float, float, float] = (700.0, 700.0, 150.0)
    swing_kd_nspm: tuple[float, float, float] = (7.0, 7.0, 7.0)
    stance_kd_nspm: tuple[float, float, float] = (7.0, 7.0, 7.0)
    stance_joint_kd_nmsprad: float = 0.2
    attitude_integral_limit: float = 0.25  # rad per (m/s), integral pitch/roll compensation
    gait: GaitConfig = field(default_factory=GaitConfig)
    footholds: FootholdConfig = field(default_factory=FootholdConfig)
    mpc: ConvexMpcConfig = field(default_factory=ConvexMpcConfig)


MPC_FORMULATIONS = {"condensed": CondensedConvexMpc, "sparse": ConvexMpc}


def build_convex_mpc(config: ConvexMpcConfig, control_dt_s: float) -> ConvexMpc | CondensedConvexMpc:
    """The convex MPC of the configured formulation, or ValueError naming the choices."""
    if config.formulation not in MPC_FORMULATIONS:
        raise ValueError(f"mpc formulation must be one of {sorted(MPC_FORMULATIONS)}, got {config.formulation!r}")
    return MPC_FORMULATIONS[config.formulation](config, control_dt_s)


class ConvexMpcLocomotion:
    """Trotting controller: one `step` per control tick gives the leg command."""

    def __init__(self, config: LocomotionConfig, geometry: LegGeometry, control_dt_s: float):
        self.config = config
        self.dt = control_dt_s
        self.hip_positions = geometry.hip_positions()
        self.gait = OffsetDurationGait(config.gait, config.mpc.iterations_between_mpc)
        self.mpc = build_convex_mpc(config.mpc, control_dt_s)
        self.stance_time = float(self.gait.stance_time_s(control_dt_s)[0])
        self.swing_time = float(self.gait.swing_time_s(control_dt_s)[0])
        self.planner = FootholdPlanner(config.footholds, self.hip_positions, self.stance_time)
        footholds = config.footholds
        self._foothold_params = np.array([self.stance_time, footholds.velocity_feedback_gain_s, footholds.max_offset_m,
                                          footholds.foothold_height_m, footholds.swing_height_m, self.swing_time])
        self.command = LegCommand.zeros()
        self._swing_kp = np.array(config.swing_kp_npm)
        self._swing_kd = np.array(config.swing_kd_nspm)
        self._stance_kd = np.array(config.stance_kd_nspm)
        self._schedule = []  # indexed by gait tick: one walk through the cycle (reset() restarts the clock)
        for _ in range(self.gait.period_ticks):
            self._schedule.append(self._tick_schedule())
            self.gait.advance()
        self.reset()

    def _tick_schedule(self) -> _TickSchedule:
        """The gait-only quantities of the gait clock's current tick, computed once at construction."""
        stance, swing_progress = self.gait.in_stance(), self.gait.swing_progress()
        column = stance[:, None]
        tables = (
            np.where(stance, self.swing_time, (1.0 - swing_progress) * self.swing_time),
            np.where(column, 0.0, self._swing_kp),
            np.where(column, self._stance_kd, self._swing_kd),
            np.where(column, self.config.stance_joint_kd_nmsprad, 0.0),
        )
        for table in tables:
            table.flags.writeable = False
        remaining, kp_cartesian, kd_cartesian, kd_joint = tables
        shape = swing_shape(swing_progress)
        shape_table = np.array([shape.blend, shape.blend_rate, shape.rising, shape.blend_z, shape.blend_z_rate],
                               dtype=float)
        shape_table.flags.writeable = False
        return _TickSchedule(stance, column, remaining, shape, kp_cartesian, kd_cartesian, kd_joint, shape_table)

    def reset(self, position: np.ndarray | None = None, yaw: float = 0.0) -> None:
        """Start a new run from the given estimated position and yaw."""
        self.gait.reset()
        self.mpc.reset()
        self.v_des = np.zeros(2)
        self.position_des = np.zeros(2) if position is None else np.array(position[:2], dtype=float)
        self.forces_world = np.zeros((NUM_LEGS, 3))
        self.swing_start = np.zeros((NUM_LEGS, 3))
        self.was_stance = np.ones(NUM_LEGS, dtype=bool)
        self.attitude_integral = np.zeros(2)  # roll, pitch
        self.footholds = np.zeros((NUM_LEGS, 3))
        self.tick = 0

    def step(self, estimate, foot_rel_body: np.ndarray, command: np.ndarray) -> LegCommand:
        """Leg command for this tick from the state estimate, foot positions and [wz, vx, vy]."""
        yaw_rate = self._references(estimate, foot_rel_body, command)
        leg_command = self._leg_command(estimate, foot_rel_body, yaw_rate)
        self.gait.advance()
        self.tick += 1
        return leg_command

    def step_compiled(self, estimate, legs: np.ndarray, command: np.ndarray, joint_speed: np.ndarray,
                      torque: np.ndarray) -> None:
        """`step` followed by `leg_torques`, with the leg side in compiled code: desired torques into torque (12,).

        legs (4, 18) is the leg-kinematics output of `estimator_kernel.leg_kinematics`.
        """
        yaw_rate = self._references(estimate, legs[:, 6:9], command)
        schedule = self._schedule[self.gait.tick]
        cmd, v_des = self.command, self.v_des
        leg_command_torques(
            estimate.position, estimate.velocity_world, estimate.R_wb, v_des[0], v_des[1], yaw_rate,
            self.planner._turn(yaw_rate), self.planner.nominal, self.planner.interleave, schedule.swing_remaining_s,
            schedule.stance, self.was_stance, schedule.shape_table, self._foothold_params, self.hip_positions,
            self.forces_world, schedule.kp_cartesian, schedule.kd_cartesian, schedule.kd_joint, legs, joint_speed,
            self.swing_start, self.footholds, cmd.p_des, cmd.v_des, cmd.force_ff, torque)
        self.was_stance = schedule.stance
        cmd.kp_cartesian, cmd.kd_cartesian, cmd.kd_joint = schedule.kp_cartesian, schedule.kd_cartesian, schedule.kd_joint
        self.gait.advance()
        self.tick += 1

    def _references(self, estimate, foot_rel_body: np.ndarray, command: np.ndarray) -> float:
        """Filter the command, move the position reference, solve the MPC when due; return the yaw rate."""
        yaw_rate, vx_command, vy_command = np.asarray(command, dtype=float)[:3].tolist()
        gain = self.config.command_filter_gain
        vx_des, vy_des = self.v_des.tolist()
        vx_des += gain * (vx_command - vx_des)
        vy_des += gain * (vy_command - vy_des)
        self.v_des[:] = vx_des, vy_des
        v_des_world = estimate.R_wb @ np.array([vx_des, vy_des, 0.0])
        self.position_des += self.dt * v_des_world[:2]
        self._update_attitude_integral(estimate)
        if self.tick % self.config.mpc.iterations_between_mpc == 0:
            self._solve_mpc(estimate, foot_rel_body, yaw_rate, v_des_world)
        return yaw_rate

    def _update_attitude_integral(self, estimate) -> None:
        """Integral pitch/roll compensation, scaled by speed as on the Mini Cheetah."""
        limit = self.config.attitude_integral_limit
        roll, pitch, _ = estimate.rpy.tolist()
        vx_des, vy_des = self.v_des.tolist()
        roll_integral, pitch_integral = self.attitude_integral.tolist()
        if abs(vx_des) > 0.2:
            pitch_integral += self.dt * (0.0 - pitch) / vx_des
        if abs(vy_des) > 0.1:
            roll_integral += self.dt * (0.0 - roll) / vy_des
        self.attitude_integral[:] = min(max(roll_integral, -limit), limit), min(max(pitch_integral, -limit), limit)

    def _solve_mpc(self, estimate, foot_rel_body: np.ndarray, yaw_rate: float, v_des_world: np.ndarray) -> None:
        """Build the reference over the horizon and solve for the stance forces."""
        horizon, dt_mpc = self.mpc.horizon, self.mpc.dt
        position = estimate.position
        clamp = self.config.position_error_clamp_m
        self.position_des = np.clip(self.position_des, position[:2] - clamp, position[:2] + clamp)
        yaw = float(estimate.rpy[2])
        steps = np.arange(1, horizon + 1)
        reference = np.zeros((horizon, 12))
        reference[:, 0] = self.v_des[1] * self.attitude_integral[0]
        reference[:, 1] = self.v_des[0] * self.attitude_integral[1]
        reference[:, 2] = yaw + steps * dt_mpc * yaw_rate
        reference[:, 3:5] = self.position_des + np.outer(steps * dt_mpc, v_des_world[:2])
        reference[:, 5] = self.config.body_height_m
        reference[:, 8] = yaw_rate
        reference[:, 9:11] = v_des_world[:2]
        x0 = np.concatenate([estimate.rpy, position, estimate.omega_world, estimate.velocity_world, [-GRAVITY_MPS2]])
        problem = MpcProblem(x0, reference, foot_rel_body @ estimate.R_wb.T, yaw,
                             self.gait.mpc_contact_table(horizon))
        self.last_problem = problem
        self.forces_world = self.mpc.solve(problem)

    def _leg_command(self, estimate, foot_rel_body: np.ndarray, yaw_rate: float) -> LegCommand:
        """Stance legs push with the MPC forces; swing legs follow their swing paths."""
        R_wb, position, velocity = estimate.R_wb, estimate.position, estimate.velocity_world
        schedule = self._schedule[self.gait.tick]
        stance = schedule.stance
        lift_off = self.was_stance & ~stance
        if lift_off.any():
            foot_world = position + foot_rel_body @ R_wb.T
            self.swing_start[lift_off] = foot_world[lift_off]
        self.was_stance = stance
        self.footholds = self.planner.plan(position, velocity, R_wb, self.v_des, yaw_rate,
                                           schedule.swing_remaining_s)
        p_world, v_world = swing_path(self.swing_start, self.footholds, schedule.swing_shape, self.swing_time,
                                      self.config.footholds.swing_height_m)
        command, column = self.command, schedule.stance_column
        command.p_des = (p_world - position) @ R_wb - self.hip_positions
        command.v_des = np.where(column, -velocity @ R_wb, (v_world - velocity) @ R_wb)
        command.kp_cartesian = schedule.kp_cartesian
        command.kd_cartesian = schedule.kd_cartesian
        command.force_ff = np.where(column, -(self.forces_world @ R_wb), 0.0)
        command.kd_joint = schedule.kd_joint
        return command
