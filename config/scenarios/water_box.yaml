# The box of water on the trunk (robot_sim/payload.py derives the sloshing model from the box).
# A 24 x 13 cm food box (inside), 11 cm tall, filled 8.5 cm deep: 2.65 kg of water plus 0.3 kg of
# container, 2.95 kg on the robot's back. Lateral first mode 2.41 Hz with 1.01 kg sloshing, fore-aft
# 1.61 Hz; damping ratio 0.5 % (Stokes layer 0.36 mm against an 8.5 cm depth). Numbers in README.
disturbances:
  water_box:
    enabled: true
    inner_length_m: 0.24
    inner_width_m: 0.13
    fill_depth_m: 0.085
    wall_height_m: 0.11
    container_mass_kg: 0.3
    damping_ratio: 0.005
