# Mini Cheetah physical model (robot_sim/robot_config.py documents every field and unit).
# Published values: Cheetah-Software MiniCheetah.h; inertias in kg m^2 as Ixx, Iyy, Izz, Ixy, Ixz, Iyz.
geometry: {abad_x_m: 0.19, abad_y_m: 0.049, abad_link_m: 0.062, thigh_m: 0.209, shank_m: 0.195, knee_y_offset_m: 0.004}
body:
  mass_kg: 3.3
  com_m: [0.0, 0.0, 0.0]
  inertia: [0.011253, 0.036203, 0.042673, 0.0, 0.0, 0.0]
abad:
  mass_kg: 0.54
  com_m: [0.0, 0.036, 0.0]
  inertia: [0.000381, 0.00056, 0.000444, 5.8e-05, 4.5e-07, 9.5e-07]
thigh:
  mass_kg: 0.634
  com_m: [0.0, 0.016, -0.02]
  inertia: [0.001983, 0.002103, 0.000408, 0.000245, 1.3e-05, 1.5e-06]
shank:
  mass_kg: 0.064
  com_m: [0.0, 0.0, -0.061]
  inertia: [0.000245, 0.000248, 6.0e-06, 0.0, 0.0, 0.0]
rotor: {mass_kg: 0.055, inertia_spin: 6.3e-05, inertia_transverse: 3.3e-05, abad_location_x_m: 0.125, hip_location_y_m: 0.04}
actuator:
  battery_voltage_v: 24.0
  motor_kt: 0.05
  motor_resistance_ohm: 0.173
  motor_torque_limit_nm: 3.0
  joint_damping_nms: 0.01
  joint_dry_friction_nm: 0.2
  abad: {gear_ratio: 6.0, torque_limit_nm: 17.0}
  hip: {gear_ratio: 6.0, torque_limit_nm: 17.0}
  knee: {gear_ratio: 9.33, torque_limit_nm: 26.0}
body_size_m: [0.38, 0.098, 0.1]
foot_radius_m: 0.02
ground_friction: 0.5
abad_range_rad: [-1.5, 1.5]
hip_range_rad: [-5.0, 5.0]
knee_range_rad: [0.12, 2.9]
physics_dt_s: 0.001
contact_solref_time_s: 0.004
contact_solimp: [0.99, 0.999, 0.001]
