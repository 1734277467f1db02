# Link profile for a real Mini Cheetah tethered to this laptop over ethernet (common/link_profile.py).
# Select it on purpose: python -m adapter.adapter_process --policy passthrough --config config/real_robot.yaml
# This is the only file in the project whose LCM URL has a TTL above 0: packets leave this host.
#
# Before the first run, route multicast through the ethernet interface that faces the robot
# (replace enp0s31f6 with yours; the robot is 10.0.0.34, give the laptop e.g. 10.0.0.2/24):
#   sudo ip link set enp0s31f6 multicast on
#   sudo ip route replace 224.0.0.0/4 dev enp0s31f6   (replace: the loopback fix's route may exist)
# then check that multicast comes back:
#   python -m common.lcm_url --lcm-url "udpm://239.255.76.67:7667?ttl=1"
# What the robot-side bridge must publish and subscribe is in docs/real_robot.md.
description: Real Mini Cheetah on its ethernet interface, one router hop (ttl=1), adapter at 50 Hz.

# Same group and port as the Mini Cheetah software; ttl=1 reaches the robot on the directly
# connected link and no further. A larger receive buffer absorbs the 500 Hz state stream during
# laptop stalls.
lcm_url: "udpm://239.255.76.67:7667?ttl=1&recv_buf_size=2097152"

adapter_process:
  period_s: 0.02                 # one tape per 20 ms of robot time; also each tape step's length
  history_s: 0.4                 # recent states kept for the policy observation (MLP H up to 39)
  robot_rate_hz: 500.0           # adapter_state rate of the robot
  restart_gap_s: 1.0             # robot clock jumping back more than this = robot restarted
  operator_sync_timeout_s: 0.05  # only used against a lockstep (simulated) robot
  waiting_status_period_s: 0.5   # WAITING status while no state arrives
  receive_buffer_bytes: 2097152  # used when lcm_url does not set recv_buf_size

# Used only when the simulated robot process runs on another machine of that network
# (python -m robot_sim.robot_process --mode realtime --config config/real_robot.yaml).
robot_process:
  max_catch_up_ticks: 10
  command_mux:
    max_delta_u: [1.0, 0.6, 0.4]  # largest |delta_u| accepted from a tape: rad/s, m/s, m/s
    max_tape_steps: 200
    max_step_s: 1.0
