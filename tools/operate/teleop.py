"""Keyboard operator: drive the robot by hand from a terminal, with a live panel of what it does.

    python -m tools.operate.teleop [--lcm-url URL] [--config PROFILE]

Keys (the panel lists them too):
  w / Up, s / Down      v_x  +/- 0.1 m/s          q, e    yaw rate +/- 0.1 rad/s (q turns left)
  a / Left, d / Right   v_y  +/- 0.05 m/s (a: to the left)       space   zero command
  1  adaptation (DMDc-MPC tapes)   2  MLP finetuning   3  DMDc finetuning   (each toggles)
  x  e-stop: the robot latches a damped stand-down until its process restarts
  Esc or Ctrl-C  quit (a real-time robot, losing its operator, ramps to zero after 0.5 s and trots in place:
                 its operator watchdog, robot_sim/operator_watchdog.py; a lockstep or fast robot keeps the last command)

Commands go out as velocity_command_t on ``operator_command`` exactly as ``tools.operate.operator_timeline``
sends a timeline's (its ``TimelinePublisher``): one per 20 ms of robot time, stamped with the
robot's state time, a keepalive every 0.1 s, and one at once on every key that changes something,
so a lockstep robot or adapter with ``--sync-operator`` is driven deterministically too. The panel
shows the command and switches, the robot's state (v, executed command, tape being played,
status) from ``adapter_state``, and the adapter's v_ss estimate, error, mode and flags from
``adapter_status``. The adapter follows the switches when started with
``--policy-config config/policies/follow_switches.yaml``.
"""

from __future__ import annotations

import argparse
import curses
import dataclasses
import sys
from typing import Any

import numpy as np

from common.lcm_url import add_lcm_url_argument, multicast_self_test, resolve_lcm_url_saying
from common.link_profile import DEFAULT_RECEIVE_BUFFER_BYTES, load_profile, with_receive_buffer
from common.stop_flag import StopFlag
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, command_tape_t, robot_state_t, velocity_command_t
from lcm_types.receiving import BadInputLog
from tools.operate.operator_timeline import TimelinePublisher

STEPS = np.array([0.1, 0.1, 0.05])  # command change per key press: [rad/s, m/s, m/s]
LIMITS = np.array([1.0, 1.5, 0.5])  # |command| at most: [rad/s, m/s, m/s]
PANEL_REFRESH_MS = 50  # key wait, and so the panel's refresh period
ESCAPE_DELAY_MS = 25  # how long curses waits after Esc for the rest of an arrow key's sequence
ESCAPE, CTRL_C = 27, 3
YAW, VX, VY = 0, 1, 2
MOVES = {  # key -> (command component, direction)
    ord("w"): (VX, +1), curses.KEY_UP: (VX, +1), ord("s"): (VX, -1), curses.KEY_DOWN: (VX, -1),
    ord("a"): (VY, +1), curses.KEY_LEFT: (VY, +1), ord("d"): (VY, -1), curses.KEY_RIGHT: (VY, -1),
    ord("q"): (YAW, +1), ord("e"): (YAW, -1),
}
TOGGLES = {
    ord("1"): velocity_command_t.FLAG_ADAPTATION_ENABLE,
    ord("2"): velocity_command_t.FLAG_MLP_FINETUNE,
    ord("3"): velocity_command_t.FLAG_DMDC_FINETUNE,
}
SWITCH_NAMES = {velocity_command_t.FLAG_ADAPTATION_ENABLE: "adaptation", velocity_command_t.FLAG_MLP_FINETUNE:
                "MLP finetune", velocity_command_t.FLAG_DMDC_FINETUNE: "DMDc finetune"}
KEY_HELP = ("w/s or Up/Down: v_x   a/d or Left/Right: v_y   q/e: yaw rate   space: stop",
            "1: adaptation   2: MLP finetune   3: DMDc finetune   x: E-STOP   Esc/Ctrl-C: quit")


def constant_names(message_type: type, prefix: str) -> dict[int, str]:
    """Value -> name (without ``prefix``) of a generated LCM type's constants starting with ``prefix``."""
    return {getattr(message_type, name): name[len(prefix):] for name in dir(message_type) if name.startswith(prefix)}


ROBOT_STATUS = constant_names(robot_state_t, "STATUS_")
ADAPTER_MODE = constant_names(adapter_status_t, "MODE_")
TAPE_POLICY = constant_names(command_tape_t, "POLICY_")


def flag_names(flags: int, message_type: type) -> str:
    """The names of the FLAG_* bits set in ``flags``, or "-"."""
    names = [name for bit, name in sorted(constant_names(message_type, "FLAG_").items()) if flags & bit]
    return "|".join(names) or "-"


class KeyboardOperator:
    """The command and switches the keys have set; a ``CommandSource`` for ``TimelinePublisher``."""

    def __init__(self):
        self.steps = np.zeros(3, dtype=int)  # command in key presses per component (no rounding drift)
        self.switches = 0
        self.estop = False

    @property
    def command(self) -> np.ndarray:
        """[yaw rate rad/s, v_x m/s, v_y m/s]; zero after an e-stop."""
        return np.zeros(3) if self.estop else np.clip(self.steps * STEPS, -LIMITS, LIMITS)

    @property
    def flags(self) -> int:
        """velocity_command_t flag bits."""
        return self.switches | (velocity_command_t.FLAG_ESTOP if self.estop else 0)

    def at(self, _t_s: float) -> tuple[np.ndarray, int]:
        """The command and flags in force (a live operator's do not depend on robot time)."""
        return self.command, self.flags

    def press(self, key: int) -> bool:
        """Apply one key; True when the command or a switch changed."""
        before = (self.command.tolist(), self.flags)
        if key in MOVES:
            component, direction = MOVES[key]
            limit_steps = int(round(LIMITS[component] / STEPS[component]))
            self.steps[component] = np.clip(self.steps[component] + direction, -limit_steps, limit_steps)
        elif key == ord(" "):
            self.steps[:] = 0
        elif key in TOGGLES:
            self.switches ^= TOGGLES[key]
        elif key == ord("x"):
            self.estop = True
        return (self.command.tolist(), self.flags) != before


@dataclasses.dataclass
class LatestMessages:
    """The newest robot state, adapter status and tape seen (None before the first)."""

    state: Any = None
    status: Any = None
    tape: Any = None


def _vector(values: Any) -> str:
    return "[" + ", ".join(f"{value:+.3f}" for value in values) + "]"


def panel_lines(operator: KeyboardOperator, latest: LatestMessages, sent: int, url: str) -> list[str]:
    """The live panel's text, one string a line."""
    switches = "  ".join(f"{name} {'ON' if operator.switches & bit else 'off'}" for bit, name in SWITCH_NAMES.items())
    lines = [f"cheetah-adapt teleop on {url}   [yaw rad/s, v_x m/s, v_y m/s]", *KEY_HELP, "",
             f"command  u = {_vector(operator.command)}   {sent} commands sent",
             f"switches {switches}{'   E-STOP SENT (latched by the robot)' if operator.estop else ''}"]
    state, status, tape = latest.state, latest.status, latest.tape
    if state is None:
        lines.append("robot    no state yet on adapter_state (is the robot process running on this URL?)")
    else:
        velocity = [state.omegaWorld[2], state.vBody[0], state.vBody[1]]
        delta_u = np.subtract(state.command_total, state.command_operator)
        lines += [f"robot    t = {state.utime * 1e-6:8.2f} s   status {ROBOT_STATUS.get(state.status, state.status)}"
                  f"   flags {flag_names(state.flags, robot_state_t)}",
                  f"         v = {_vector(velocity)}   executed u + du = {_vector(state.command_total)}",
                  f"tape     du now = {_vector(delta_u)}   tape {state.tape_sequence} step {state.tape_step}"]
    if tape is not None:
        lines.append(f"         latest tape {tape.sequence}: {TAPE_POLICY.get(tape.policy, tape.policy)}, "
                     f"{tape.num_steps} steps, first {_vector(tape.delta_u[0]) if tape.num_steps else '-'}")
    if status is None:
        lines.append("adapter  no status yet on adapter_status")
    else:
        lines += [f"adapter  mode {ADAPTER_MODE.get(status.mode, status.mode)}   "
                  f"flags {flag_names(status.flags, adapter_status_t)}",
                  f"         v_ss = {_vector(status.velocity_steady_state)}   e = {_vector(status.error)}"]
    return lines


class Teleop:
    """Keyboard operator, publisher and panel over one LCM handle."""

    def __init__(self, url: str):
        self.url = url
        self.operator = KeyboardOperator()
        self.publisher = TimelinePublisher(self.operator, url)
        self.latest = LatestMessages()
        self.bad_input = BadInputLog()
        for channel, message_type, field in ((channels.ADAPTER_STATE, robot_state_t, "state"),
                                             (channels.ADAPTER_STATUS, adapter_status_t, "status"),
                                             (channels.ADAPTER_TAPE, command_tape_t, "tape")):
            self.publisher.lcm.subscribe(channel, self._keeper(message_type, field))

    def _keeper(self, message_type: type, field: str):
        """An LCM handler keeping the newest good ``message_type`` in ``self.latest.<field>``."""
        def keep(channel: str, data: bytes) -> None:
            message = self.bad_input.decode(channel, message_type, data)
            if message is not None:
                setattr(self.latest, field, message)
        return keep

    def press(self, key: int) -> None:
        """Apply a key; send the new command at once when it changed something."""
        if self.operator.press(key):
            self.publisher.publish_now()

    def serve_once(self) -> None:
        """Handle what arrived (answering new robot time) and send a keepalive when due."""
        self.publisher.serve_once(0.0)


def _draw(screen: Any, lines: list[str]) -> None:
    """Redraw the panel, cutting lines to the terminal's size."""
    screen.erase()
    height, width = screen.getmaxyx()
    for row, line in enumerate(lines[:height]):
        screen.addnstr(row, 0, line, max(0, width - 1))
    screen.refresh()


def drive(screen: Any, teleop: Teleop, stop: StopFlag) -> None:
    """The curses loop: keys in, commands out, panel redrawn, until Esc, Ctrl-C or a stop signal."""
    curses.set_escdelay(ESCAPE_DELAY_MS)
    try:
        curses.curs_set(0)
    except curses.error:
        pass  # a terminal without an invisible cursor
    screen.keypad(True)
    screen.timeout(PANEL_REFRESH_MS)
    while not stop():
        _draw(screen, panel_lines(teleop.operator, teleop.latest, teleop.publisher.sent, teleop.url))
        key = screen.getch()
        if key in (ESCAPE, CTRL_C):
            break
        if key != -1:
            teleop.press(key)
        teleop.serve_once()


def run(*, lcm_url: str) -> int:
    """Self-test the URL, then drive until quit; returns the exit status."""
    url = with_receive_buffer(lcm_url, DEFAULT_RECEIVE_BUFFER_BYTES)
    ok, message = multicast_self_test(url)
    if not ok:
        print(message, flush=True)
        return 2
    if not sys.stdin.isatty():
        print("teleop: needs a terminal (stdin is not a TTY); for scripted commands use tools.operate.operator_timeline",
              flush=True)
        return 2
    teleop = Teleop(url)
    stop = StopFlag()
    stop.install()
    curses.wrapper(drive, teleop, stop)
    command = teleop.operator.command
    print(f"teleop: sent {teleop.publisher.sent} commands; last u = {_vector(command)}, flags "
          f"{flag_names(teleop.operator.flags, velocity_command_t)}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the keyboard operator."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_lcm_url_argument(parser)
    parser.add_argument("--config", default=None, help="link profile YAML (only its lcm_url is used)")
    args = parser.parse_args(argv)
    return run(lcm_url=resolve_lcm_url_saying(args.lcm_url, load_profile(args.config).lcm_url, "teleop"))


if __name__ == "__main__":
    sys.exit(main())
