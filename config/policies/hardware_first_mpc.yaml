# First DMDc-MPC runs on a real robot (docs/real_robot.md, stage 5): |du| at most 0.1 rad/s, 0.1 m/s, 0.1 m/s
# (the framework's default box is 0.5, 0.5, 0.4). The other MPC settings keep the framework's defaults.
mpc:
  max_offset: [0.1, 0.1, 0.1]
