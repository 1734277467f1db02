"""Hello, robot: send a velocity command over LCM and print the robot's state (python examples/hello_client.py)."""
import argparse
import time

import lcm

from lcm_types.cheetah_lcm import robot_state_t, velocity_command_t

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--lcm-url", default="udpm://239.255.76.67:7667?ttl=0")  # ttl=0: this host only
parser.add_argument("--vx", type=float, default=0.5, help="forward velocity to ask for, m/s")
parser.add_argument("--seconds", type=float, default=5.0)
args = parser.parse_args()
link, latest = lcm.LCM(args.lcm_url), {}
link.subscribe("adapter_state", lambda channel, data: latest.update(state=robot_state_t.decode(data)))
command = velocity_command_t()
command.command = [0.0, args.vx, 0.0]  # [yaw rate rad/s, v_x m/s, v_y m/s]
start = time.monotonic()
while time.monotonic() - start < args.seconds:
    command.sequence += 1
    link.publish("operator_command", command.encode())  # every 20 ms, inside the robot's 0.5 s watchdog
    link.handle_timeout(20)
    if "state" in latest and command.sequence % 25 == 0:  # twice a second
        s = latest.pop("state")
        print(f"t={s.utime * 1e-6:6.2f} s  status={s.status}  v_x={s.vBody[0]:+.2f} m/s  u={list(s.command_total)}")
