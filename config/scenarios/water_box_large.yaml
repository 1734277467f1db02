# A large box of water for validating Figure 7's command-change slew rate on a box it was not chosen on
# (tools/paper/figure7_validation.py): 0.30 x 0.18 m inside, filled 0.07 m deep; lateral first mode 1.91 Hz,
# 3.78 kg of water, 2.11 kg sloshing (robot_sim/payload.py). Container and damping as water_box.yaml.
disturbances:
  water_box:
    enabled: true
    inner_length_m: 0.30
    inner_width_m: 0.18
    fill_depth_m: 0.07
    wall_height_m: 0.10
    container_mass_kg: 0.3
    damping_ratio: 0.005
