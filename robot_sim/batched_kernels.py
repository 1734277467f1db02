"""Compiled per-tick work of many robots in one call: the estimator tick, the command filter and the leg side.

Each kernel loops over the robots of a batch (leading axis N) and calls, per robot, the same
compiled functions the single-robot tick calls (`estimator_kernel.estimator_tick`,
`legs_kernel.leg_command_torques`, `legs_kernel.motor_torque`), so a robot in a batch does the
same arithmetic as a robot alone; what one call saves is the Python dispatch of N calls. The
scalar steps the single robot does in Python (`ConvexMpcLocomotion._references` and
`_update_attitude_integral`) are written here as the same IEEE operations in the same order.
MuJoCo's buffers of each robot come in as typed lists of its `MjData` arrays (they never move).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robot_sim.estimator_kernel import EST_R_WB, EST_RPY, estimator_tick
from robot_sim.legs_kernel import leg_command_torques, motor_torque

NUM_LEGS = 4
JOINTS = 3 * NUM_LEGS
# Locomotion scalars of the filter kernel: [command filter gain, control dt s, attitude integral limit].
FILTER_GAIN, CONTROL_DT, ATTITUDE_LIMIT = range(3)
# Offsets into each robot's MjData arrays: [first joint in qpos, first joint in qvel, first actuator in ctrl].
QPOS_START, QVEL_START, CTRL_START = range(3)
# Motor model rows (JOINTS each): gear, back-EMF per speed, output limit; scalars torque per volt, voltage.
MOTOR_GEAR, MOTOR_BACK_EMF, MOTOR_LIMIT = range(3)


@njit(cache=True)
def estimate_and_filter(active, sensordata, qpos, qvel, starts, imu_adr, uniform, bounds, geometry, hips,
                        half_yaw, X, prior_input, kf_params, phase, imu, legs, contact, estimate, R,
                        command, v_des, attitude_integral, params, ok):
    """Per active robot: the estimator tick (uniform draws in [0, 1) as numpy's uniform(-1, 1) uses them),
    then the command filter and the attitude integral of `ConvexMpcLocomotion._references`.

    command (N, 3) is the total command [wz, vx, vy]; ok[i] is False where a sensor value was not finite.
    """
    noise = np.empty(9)
    gain, dt, limit = params[FILTER_GAIN], params[CONTROL_DT], params[ATTITUDE_LIMIT]
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        for k in range(9):
            noise[k] = -1.0 + 2.0 * uniform[i, k]
        q = qpos[i][starts[QPOS_START]:starts[QPOS_START] + JOINTS]
        qd = qvel[i][starts[QVEL_START]:starts[QVEL_START] + JOINTS]
        ok[i] = estimator_tick(sensordata[i], imu_adr, noise, bounds, q, qd, geometry, hips, half_yaw[i], X[i],
                               prior_input[i], kf_params, phase, imu[i], legs[i], contact[i], estimate[i])
        if not ok[i]:
            continue
        for row in range(3):
            for col in range(3):
                R[i, row, col] = estimate[i, EST_R_WB.start + 3 * row + col]
        vx_des = v_des[i, 0] + gain * (command[i, 1] - v_des[i, 0])
        vy_des = v_des[i, 1] + gain * (command[i, 2] - v_des[i, 1])
        v_des[i, 0], v_des[i, 1] = vx_des, vy_des
        roll, pitch = estimate[i, EST_RPY.start], estimate[i, EST_RPY.start + 1]
        roll_integral, pitch_integral = attitude_integral[i, 0], attitude_integral[i, 1]
        if abs(vx_des) > 0.2:
            pitch_integral += dt * (0.0 - pitch) / vx_des
        if abs(vy_des) > 0.1:
            roll_integral += dt * (0.0 - roll) / vy_des
        attitude_integral[i, 0] = min(max(roll_integral, -limit), limit)
        attitude_integral[i, 1] = min(max(pitch_integral, -limit), limit)


@njit(cache=True)
def legs_and_first_motor_step(active, estimate, R, v_des, command, turn_T, nominal, interleave, swing_remaining,
                              stance, was_stance, shape, foothold_params, hips, forces_world, kp, kd, kd_joint,
                              legs, qvel, ctrl, starts, footholds, swing_start, p_des, v_leg, force_ff, torque,
                              motor, torque_per_volt, voltage):
    """Per active robot: the leg side (`leg_command_torques`) and the motor model into ctrl for the first physics step."""
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        qd = qvel[i][starts[QVEL_START]:starts[QVEL_START] + JOINTS]
        leg_command_torques(estimate[i, 0:3], estimate[i, 3:6], R[i], v_des[i, 0], v_des[i, 1], command[i, 0],
                            turn_T[i], nominal, interleave, swing_remaining, stance, was_stance, shape,
                            foothold_params, hips, forces_world[i], kp, kd, kd_joint, legs[i], qd, swing_start[i],
                            footholds[i], p_des[i], v_leg[i], force_ff[i], torque[i])
        motor_torque(torque[i], qd, motor[MOTOR_GEAR], motor[MOTOR_BACK_EMF], torque_per_volt, voltage,
                     motor[MOTOR_LIMIT], ctrl[i][starts[CTRL_START]:starts[CTRL_START] + JOINTS])


@njit(cache=True)
def motor_step(active, torque, qvel, ctrl, starts, motor, torque_per_volt, voltage):
    """Per active robot: the motor model of a later physics step of the tick into ctrl."""
    for i in range(active.shape[0]):
        if not active[i]:
            continue
        qd = qvel[i][starts[QVEL_START]:starts[QVEL_START] + JOINTS]
        motor_torque(torque[i], qd, motor[MOTOR_GEAR], motor[MOTOR_BACK_EMF], torque_per_volt, voltage,
                     motor[MOTOR_LIMIT], ctrl[i][starts[CTRL_START]:starts[CTRL_START] + JOINTS])


@njit(cache=True)
def replay_stand_up(sensordata_log, q_log, qd_log, uniform, imu_adr, bounds, geometry, hips, phase, half_yaw, X,
                    prior_input, kf_params, imu, legs, contact, estimate):
    """The estimator ticks of a recorded stand-up (sensor buffer, joint angles and speeds per tick) with one
    robot's uniform draws (T, 9); False when a reading was not finite."""
    noise = np.empty(9)
    for tick in range(q_log.shape[0]):
        for k in range(9):
            noise[k] = -1.0 + 2.0 * uniform[tick, k]
        if not estimator_tick(sensordata_log[tick], imu_adr, noise, bounds, q_log[tick], qd_log[tick], geometry,
                              hips, half_yaw, X, prior_input, kf_params, phase, imu, legs, contact, estimate):
            return False
    return True
