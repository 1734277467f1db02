# A small box of water for validating Figure 7's command-change slew rate on a box it was not chosen on
# (tools/paper/figure7_validation.py): 0.18 x 0.10 m inside, filled 0.06 m deep; lateral first mode 2.73 Hz,
# 1.08 kg of water, 0.44 kg sloshing (robot_sim/payload.py). Container and damping as water_box.yaml.
disturbances:
  water_box:
    enabled: true
    inner_length_m: 0.18
    inner_width_m: 0.10
    fill_depth_m: 0.06
    wall_height_m: 0.08
    container_mass_kg: 0.3
    damping_ratio: 0.005
