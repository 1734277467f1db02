# Disturbance suite (tools/paper/disturbance_suite): which cases are TUNING (parameters may be chosen by
# looking at them) and which are VALIDATION (claims are judged on them; no parameter is chosen on them).
# Fixed before any tuning (issue 16). Validation uses its own seeds and magnitudes that no tuning case has.
#
# Claims (a)-(d) are judged on the PLANAR error |(true - commanded) v_x, v_y| after start-up (one measure for
# every family); the error along the case's axis ("along the disturbance") is reported beside it, and the
# finetuning check (mpc+finetune vs mpc under a lateral-trot load) uses it, as issue 16 states that check.
# A case names an operating point, the axis its error is scored along ("along the disturbance"), and one or
# more disturbances (several make a combination):
#   load:     {mass_kg, offset_m: [x, y, z]}   a point mass at offset_m from the trunk CoM (body frame),
#                                               folded into the trunk's mass, CoM and inertia
#   push:     {force_n: [fx, fy], start_s, duration_s}   constant force, heading frame at its start
#   kicks:    {impulse_ns: [jx, jy], times_s: [...], signs: [...]}   heading frame, each delayed by a seeded
#                                               part of one gait cycle (as Figure 6's kick phases)
#   friction: ground friction coefficient
#   tilt:     {roll_deg, pitch_deg}            gravity tilted in the world frame (a slope proxy)
duration_s: 12.0  # s per run
startup_s: 2.0  # s: the stand-up and first strides are not scored and do not count for the guard's engagement
points:  # operator command [wz rad/s, vx m/s, vy m/s] (tools/pipeline/impulse_protocol.py OPERATING_POINTS)
  forward_slow: [0.0, 0.5, 0.0]
  forward: [0.0, 1.0, 0.0]
  lateral: [0.0, 0.0, 0.33]
  turn: [0.33, 1.0, 0.0]
tuning:
  seeds: [0, 1]
  cases:
    - {name: load_2kg_offcentre_fwd, family: load, point: forward, axis: vx, load: {mass_kg: 2.0, offset_m: [0.02, 0.04, 0.03]}}
    - {name: load_2.5kg_right_lat, family: load, point: lateral, axis: vy, load: {mass_kg: 2.5, offset_m: [0.0, -0.03, 0.03]}}
    - {name: push_8N_left_fwd, family: push, point: forward, axis: vy, push: {force_n: [0.0, 8.0], start_s: 4.0, duration_s: 3.0}}
    - {name: kicks_4.5Ns_lateral_fwd, family: kicks, point: forward, axis: vy, kicks: {impulse_ns: [0.0, 4.5], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
    - {name: friction_0.35_kicks_fwd, family: friction, point: forward, axis: vy, friction: 0.35, kicks: {impulse_ns: [0.0, 4.5], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
    - {name: friction_0.5_kicks_lat, family: friction, point: lateral, axis: vx, friction: 0.5, kicks: {impulse_ns: [4.5, 0.0], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
    - {name: tilt_roll5_fwdslow, family: tilt, point: forward_slow, axis: vy, tilt: {roll_deg: 5.0, pitch_deg: 0.0}}
    - {name: load_1.5kg_kicks_turn, family: combination, point: turn, axis: vy, load: {mass_kg: 1.5, offset_m: [0.0, 0.03, 0.02]}, kicks: {impulse_ns: [0.0, 4.0], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
validation:
  seeds: [10, 11]
  cases:
    - {name: load_1kg_left_fwdslow, family: load, point: forward_slow, axis: vx, load: {mass_kg: 1.0, offset_m: [0.0, 0.05, 0.03]}}
    - {name: load_3kg_rear_fwd, family: load, point: forward, axis: vx, load: {mass_kg: 3.0, offset_m: [-0.02, 0.0, 0.04]}}
    - {name: load_2kg_frontleft_lat, family: load, point: lateral, axis: vy, load: {mass_kg: 2.0, offset_m: [0.03, 0.03, 0.02]}}
    - {name: load_1.5kg_frontright_turn, family: load, point: turn, axis: vx, load: {mass_kg: 1.5, offset_m: [0.02, -0.04, 0.03]}}
    - {name: push_10N_left_fwdslow, family: push, point: forward_slow, axis: vy, push: {force_n: [0.0, 10.0], start_s: 4.0, duration_s: 3.0}}
    - {name: push_6N_back_lat, family: push, point: lateral, axis: vx, push: {force_n: [-6.0, 0.0], start_s: 4.5, duration_s: 4.0}}
    - {name: push_6N_right_turn, family: push, point: turn, axis: vy, push: {force_n: [0.0, -6.0], start_s: 4.0, duration_s: 2.5}}
    - {name: kicks_3.5Ns_forward_lat, family: kicks, point: lateral, axis: vx, kicks: {impulse_ns: [3.5, 0.0], times_s: [4.0, 6.5, 9.0], signs: [1, -1, -1]}}
    - {name: kicks_5.5Ns_lateral_fwdslow, family: kicks, point: forward_slow, axis: vy, kicks: {impulse_ns: [0.0, 5.5], times_s: [4.0, 6.5, 9.0], signs: [-1, 1, 1]}}
    - {name: kicks_diagonal_fwd, family: kicks, point: forward, axis: vy, kicks: {impulse_ns: [3.0, 3.0], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
    - {name: friction_0.3_fwdslow, family: friction, point: forward_slow, axis: vx, friction: 0.3}
    - {name: friction_0.45_lat, family: friction, point: lateral, axis: vy, friction: 0.45}
    - {name: friction_0.6_kicks_turn, family: friction, point: turn, axis: vy, friction: 0.6, kicks: {impulse_ns: [0.0, 4.0], times_s: [4.0, 6.5, 9.0], signs: [1, -1, 1]}}
    - {name: tilt_roll-4_lat, family: tilt, point: lateral, axis: vy, tilt: {roll_deg: -4.0, pitch_deg: 0.0}}
    - {name: tilt_pitch4_fwd, family: tilt, point: forward, axis: vx, tilt: {roll_deg: 0.0, pitch_deg: 4.0}}
    - {name: load_2kg_kicks_fwd, family: combination, point: forward, axis: vy, load: {mass_kg: 2.0, offset_m: [0.0, -0.04, 0.03]}, kicks: {impulse_ns: [0.0, 4.0], times_s: [4.0, 6.5, 9.0], signs: [-1, 1, -1]}}
    - {name: load_1.5kg_friction_0.4_fwdslow, family: combination, point: forward_slow, axis: vx, friction: 0.4, load: {mass_kg: 1.5, offset_m: [0.02, 0.02, 0.03]}}
