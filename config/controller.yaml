# Convex MPC locomotion (robot_sim/locomotion.py, cmpc.py, swing.py, gait.py). Published Mini Cheetah values.
body_height_m: 0.29
command_filter_gain: 0.1
position_error_clamp_m: 0.1
swing_kp_npm: [700.0, 700.0, 150.0]
swing_kd_nspm: [7.0, 7.0, 7.0]
stance_kd_nspm: [7.0, 7.0, 7.0]
stance_joint_kd_nmsprad: 0.2
attitude_integral_limit: 0.25
gait:
  segments: 10
  offsets: [0, 5, 5, 0]
  durations: [5, 5, 5, 5]
footholds:
  lateral_offset_m: 0.065
  interleave_y: [-0.08, 0.08, 0.02, -0.02]
  interleave_gain: -0.2
  velocity_feedback_gain_s: 0.03
  max_offset_m: 0.3
  foothold_height_m: -0.003
  swing_height_m: 0.06
mpc:
  horizon: 10
  iterations_between_mpc: 13
  mass_kg: 9.0
  inertia_body_kgm2: [0.07, 0.26, 0.242]
  state_weights: [0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1]
  force_weight: 4.0e-05
  friction_coefficient: 0.4
  max_normal_force_n: 120.0
  solver_eps: 2.0e-06
  solver_max_iter: 4000
  solver: daqp  # QP solver of the condensed convex MPC (daqp, quadprog or osqp)
  formulation: condensed  # condensed (stance forces only, dense QP) or sparse (states and inputs, OSQP: the reference)
