"""A recorded run's robot states as the C++ fake robot's replay file: the bridge's dry run without a robot.

    python -m tools.operate.bridge_replay LOG --out replay.txt
    build/bridge/fake_robot --lcm-url "udpm://239.255.76.67:7667?ttl=0" --replay replay.txt [--mode realtime]

Each ``adapter_state`` of an lcm-logger log (a simulator run, ``robot_process`` or the launcher
with lcm-logger beside it) becomes one ``tick`` line of ``bridge/tools/replay_format.hpp``: the
robot clock, the controller's status (0 walking, 1 standing up, 2 fallen; the statuses the bridge
computes itself, safety fallback and operator timeout, replay as walking), the e-stop, the
operator command u, the seven estimator fields and the gait's phases, in sequence order, lockstep
resends read once. ``fake_robot`` then calls ``RobotBridge::tick`` with them as a Cheetah-Software
controller would, against a live adapter.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import lcm

from lcm_types import channels, wire
from lcm_types.cheetah_lcm import robot_state_t

CONTROLLER_STATUS = {robot_state_t.STATUS_STANDING_UP: 1, robot_state_t.STATUS_FALLEN: 2}  # else 0: walking
FIELDS = ("command_operator", "p", "vWorld", "vBody", "rpy", "omegaBody", "omegaWorld", "quat", "contact_phase",
          "stance_progress")


def replay_line(state: robot_state_t) -> str:
    """The fake robot's tick line for one recorded state (numbers as Python's repr: exact round trip)."""
    numbers = [value for name in FIELDS for value in getattr(state, name)]
    estop = int(state.status == robot_state_t.STATUS_ESTOP)
    return " ".join(["tick", str(state.utime), str(CONTROLLER_STATUS.get(state.status, 0)), "0", str(estop),
                     *(repr(float(value)) for value in numbers)])


def recorded_states(log_path: pathlib.Path) -> list[robot_state_t]:
    """The log's robot states by sequence, the first copy of each (a resend repeats the state)."""
    states: dict[int, robot_state_t] = {}
    event_log = lcm.EventLog(str(log_path), "r")
    try:
        for event in event_log:
            if event.channel == channels.ADAPTER_STATE:
                message, _reason = wire.decode_or_none(robot_state_t, event.data)
                if message is not None:
                    states.setdefault(message.sequence, message)
    finally:
        event_log.close()
    return [states[sequence] for sequence in sorted(states)]


def run(*, log_path: pathlib.Path, out: pathlib.Path) -> int:
    """Write the replay file; 0, or 2 with a line saying why not."""
    if not log_path.is_file():
        print(f"bridge_replay: {log_path}: no such log", file=sys.stderr)
        return 2
    states = recorded_states(log_path)
    if not states:
        print(f"bridge_replay: {log_path} holds no {channels.ADAPTER_STATE} messages", file=sys.stderr)
        return 2
    gaps = states[-1].sequence - states[0].sequence + 1 - len(states)
    out.write_text("".join(replay_line(state) + "\n" for state in states))
    print(f"bridge_replay: {len(states)} ticks ({states[-1].utime * 1e-6:.2f} s of robot time, {gaps} states "
          f"missing from the log) -> {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and write the replay file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=pathlib.Path, help="lcm-logger log holding adapter_state")
    parser.add_argument("--out", type=pathlib.Path, required=True, help="replay file for bridge/tools/fake_robot")
    args = parser.parse_args(argv)
    return run(log_path=args.log, out=args.out)


if __name__ == "__main__":
    sys.exit(main())
