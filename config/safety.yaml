# Robot-side safety checker and e-stop (robot_sim/safety.py SafetyConfig documents every field).
# State before control: a finite estimate, |roll| and |pitch| (rad, Cheetah-Software checkSafeOrientation).
# Command after the mux: |delta_u| per axis [wz rad/s, vx m/s, vy m/s] and its change per 2 ms control tick.
# On failure: tapes ignored, operator command alone, STATUS_SAFETY_FALLBACK until no failure for hold_s.
enabled: true
max_roll_rad: 0.5
max_pitch_rad: 0.5
max_delta_u: [1.0, 0.6, 0.4]
max_delta_u_step: [0.5, 0.25, 0.25]
hold_s: 1.0
# E-stop: latched damped stand-down, joint torque -kd qd (N m s/rad); cleared by restarting the robot process.
estop_joint_damping_nms: 2.0
# Operator watchdog, real-time robot only: no operator_command for operator_timeout_s (s) ramps the command
# to zero at operator_stop_deceleration [rad/s^2, m/s^2, m/s^2] and trots in place, STATUS_OPERATOR_TIMEOUT,
# tapes ignored; a fresh command resumes. 0 s turns it off.
operator_timeout_s: 0.5
operator_stop_deceleration: [4.0, 2.0, 2.0]
