# The box of water on the trunk (robot_sim/payload.py derives the sloshing model from the box).
disturbances:
  water_box:
    enabled: true
    inner_length_m: 0.22
    inner_width_m: 0.15
    fill_depth_m: 0.06
    container_mass_kg: 0.3
    damping_ratio: 0.03
