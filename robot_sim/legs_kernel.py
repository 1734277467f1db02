"""Compiled twin of the per-tick leg side: footholds, swing paths, leg commands, J^T torques, motor model.

The same arithmetic as `swing.FootholdPlanner.plan`, `swing.swing_path`,
`locomotion.ConvexMpcLocomotion._leg_command`, `leg_control.leg_torques` and
`actuator.MotorModel.torque`, as loops numba compiles. Those numpy versions stay the reference
(`tests/test_compiled_tick.py` compares both on the same inputs).
"""

from __future__ import annotations

from numba import njit

from robot_sim.constants import GRAVITY_MPS2

NUM_LEGS = 4
# Rows of the swing-shape table (4 legs per row), as in swing.SwingShape.
SHAPE_BLEND, SHAPE_BLEND_RATE, SHAPE_RISING, SHAPE_BLEND_Z, SHAPE_BLEND_Z_RATE = range(5)
# Foothold parameters: [stance time s, velocity feedback gain s, max offset m, foothold z m, swing height m, swing time s].
FOOTHOLD_PARAMS = 6


@njit(cache=True)
def _clamp(value, limit):
    """value clipped to [-limit, limit]."""
    return min(max(value, -limit), limit)


@njit(cache=True)
def plan_footholds(position, velocity, R, vx_des, vy_des, yaw_rate, turn_T, nominal, interleave,
                   swing_remaining, params, footholds):
    """World footholds (4, 3) of the Raibert heuristic (swing.FootholdPlanner.plan)."""
    stance_time, gain, limit, foothold_z = params[0], params[1], params[2], params[3]
    speed = abs(vx_des)
    vx, vy = velocity[0], velocity[1]
    vx_des_world = R[0, 0] * vx_des + R[0, 1] * vy_des
    vy_des_world = R[1, 0] * vx_des + R[1, 1] * vy_des
    centrifugal = 0.5 * position[2] / GRAVITY_MPS2
    dx = vx * 0.5 * stance_time + gain * (vx - vx_des_world) + centrifugal * vy * yaw_rate
    dy = vy * 0.5 * stance_time + gain * (vy - vy_des_world) - centrifugal * vx * yaw_rate
    dx, dy = _clamp(dx, limit), _clamp(dy, limit)
    for leg in range(NUM_LEGS):
        pattern0 = nominal[leg, 0] + speed * interleave[leg, 0]
        pattern1 = nominal[leg, 1] + speed * interleave[leg, 1]
        pattern2 = nominal[leg, 2] + speed * interleave[leg, 2]
        body0 = pattern0 * turn_T[0, 0] + pattern1 * turn_T[1, 0] + pattern2 * turn_T[2, 0]
        body1 = pattern0 * turn_T[0, 1] + pattern1 * turn_T[1, 1] + pattern2 * turn_T[2, 1]
        body2 = pattern0 * turn_T[0, 2] + pattern1 * turn_T[1, 2] + pattern2 * turn_T[2, 2]
        body0 += swing_remaining[leg] * vx_des
        body1 += swing_remaining[leg] * vy_des
        body2 += swing_remaining[leg] * 0.0
        for axis in range(2):
            footholds[leg, axis] = (body0 * R[axis, 0] + body1 * R[axis, 1] + body2 * R[axis, 2]) + position[axis]
        footholds[leg, 0] += dx
        footholds[leg, 1] += dy
        footholds[leg, 2] = foothold_z


@njit(cache=True)
def leg_command_torques(position, velocity, R, vx_des, vy_des, yaw_rate, turn_T, nominal, interleave,
                        swing_remaining, stance, was_stance, shape, params, hips, forces_world, kp, kd, kd_joint,
                        legs, qd, swing_start, footholds, p_des, v_des, force_ff, torque):
    """Leg commands and desired joint torques (12,) of one control tick (ConvexMpcLocomotion._leg_command).

    legs (4, 18) is the kinematics output of estimator_kernel.leg_kinematics (foot position, velocity,
    position relative to the CoM, Jacobian); swing_start is updated in place on lift-off.
    """
    for leg in range(NUM_LEGS):
        if was_stance[leg] and not stance[leg]:
            for axis in range(3):
                swing_start[leg, axis] = position[axis] + (R[axis, 0] * legs[leg, 6] + R[axis, 1] * legs[leg, 7]
                                                           + R[axis, 2] * legs[leg, 8])
    plan_footholds(position, velocity, R, vx_des, vy_des, yaw_rate, turn_T, nominal, interleave, swing_remaining,
                   params, footholds)
    height, swing_time = params[4], params[5]
    p_world, v_world = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for leg in range(NUM_LEGS):
        x0, y0, z0 = swing_start[leg, 0], swing_start[leg, 1], swing_start[leg, 2]
        b, db = shape[SHAPE_BLEND, leg], shape[SHAPE_BLEND_RATE, leg]
        bz, dbz = shape[SHAPE_BLEND_Z, leg], shape[SHAPE_BLEND_Z_RATE, leg]
        dx, dy = footholds[leg, 0] - x0, footholds[leg, 1] - y0
        z_apex = z0 + height
        if shape[SHAPE_RISING, leg] != 0.0:
            z_from, z_to = z0, z_apex
        else:
            z_from, z_to = z_apex, footholds[leg, 2]
        z_rise = z_to - z_from
        p_world[0], p_world[1], p_world[2] = x0 + b * dx, y0 + b * dy, z_from + bz * z_rise
        v_world[0], v_world[1] = db * dx / swing_time, db * dy / swing_time
        v_world[2] = dbz * z_rise * (2 / swing_time)
        for axis in range(3):  # row vector times R: R^T x
            p_des[leg, axis] = ((p_world[0] - position[0]) * R[0, axis] + (p_world[1] - position[1]) * R[1, axis]
                                + (p_world[2] - position[2]) * R[2, axis]) - hips[leg, axis]
            if stance[leg]:
                v_des[leg, axis] = -velocity[0] * R[0, axis] + -velocity[1] * R[1, axis] + -velocity[2] * R[2, axis]
                force_ff[leg, axis] = -(forces_world[leg, 0] * R[0, axis] + forces_world[leg, 1] * R[1, axis]
                                        + forces_world[leg, 2] * R[2, axis])
            else:
                v_des[leg, axis] = ((v_world[0] - velocity[0]) * R[0, axis] + (v_world[1] - velocity[1]) * R[1, axis]
                                    + (v_world[2] - velocity[2]) * R[2, axis])
                force_ff[leg, axis] = 0.0
        force = [0.0, 0.0, 0.0]
        for axis in range(3):
            force[axis] = (force_ff[leg, axis] + kp[leg, axis] * (p_des[leg, axis] - legs[leg, axis])
                           + kd[leg, axis] * (v_des[leg, axis] - legs[leg, 3 + axis]))
        damping_column = kd_joint.shape[1] > 1  # (4, 3) per joint, or (4, 1) per leg
        for joint in range(3):
            tau = (force[0] * legs[leg, 9 + joint] + force[1] * legs[leg, 12 + joint]
                   + force[2] * legs[leg, 15 + joint])
            torque[3 * leg + joint] = tau + kd_joint[leg, joint if damping_column else 0] * (0.0 - qd[3 * leg + joint])


@njit(cache=True)
def motor_torque(desired, speed, gear, back_emf_per_speed, torque_per_volt, voltage, output_limit, produced):
    """Voltage-limited produced joint torques (actuator.MotorModel.torque) into produced (12,)."""
    for joint in range(desired.shape[0]):
        back_emf = speed[joint] * back_emf_per_speed[joint]
        volts = desired[joint] / gear[joint] / torque_per_volt + back_emf
        volts = min(max(volts, -voltage), voltage)
        value = torque_per_volt * (volts - back_emf)
        value *= gear[joint]
        limit = output_limit[joint]
        produced[joint] = min(max(value, -limit), limit)
