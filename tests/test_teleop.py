"""The keyboard operator: key handling, the panel, and the real tool driven through a pseudo-terminal, with the
commands it sends checked on the wire."""

from __future__ import annotations

import curses
import fcntl
import os
import pty
import struct
import subprocess
import termios
import threading
import time

import lcm
import numpy as np
import pytest

from lcm_process_support import REPO_ROOT, TEST_ENVIRONMENT, private_url, require_multicast
from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, robot_state_t, velocity_command_t
from lcm_types.receiving import handle_pending
from tools.operate import teleop
from tools.operate.process_group import python_module

WALL_TIMEOUT_S = 30.0
ADAPT = velocity_command_t.FLAG_ADAPTATION_ENABLE
MLP = velocity_command_t.FLAG_MLP_FINETUNE
ESTOP = velocity_command_t.FLAG_ESTOP
TERMINAL_ROWS, TERMINAL_COLUMNS = 40, 160
UP_ARROW = b"\x1bOA"  # xterm's cursor-up in keypad-transmit mode, which curses switches on


def test_keys_set_command_switches_and_estop() -> None:
    operator = teleop.KeyboardOperator()
    for key in "www":
        assert operator.press(ord(key))
    assert operator.press(curses.KEY_LEFT) and operator.press(ord("q"))
    np.testing.assert_allclose(operator.command, [0.1, 0.3, 0.05])
    for _ in range(40):
        operator.press(ord("w"))
    assert operator.command[1] == pytest.approx(teleop.LIMITS[1])  # clamped
    assert not operator.press(ord("w"))  # at the limit nothing changes, so nothing extra is sent
    assert operator.press(ord("1")) and operator.press(ord("2")) and operator.press(ord("2"))
    assert operator.flags == ADAPT
    assert not operator.press(ord("z"))  # unbound key
    assert operator.press(ord("x"))
    assert operator.flags == ADAPT | ESTOP and not operator.command.any()
    assert not operator.press(ord("w"))  # after the e-stop the command stays zero


def test_panel_shows_command_state_tape_and_status() -> None:
    operator, latest = teleop.KeyboardOperator(), teleop.LatestMessages()
    operator.press(ord("w"))
    assert any("no state yet" in line for line in teleop.panel_lines(operator, latest, 0, "memq://"))
    latest.state, latest.status = robot_state_t(), adapter_status_t()
    latest.state.vBody, latest.state.command_total = [0.25, 0.0, 0.0], [0.0, 0.35, 0.0]
    latest.state.status, latest.state.tape_sequence, latest.state.tape_step = robot_state_t.STATUS_ESTOP, 12, 3
    latest.status.mode, latest.status.velocity_steady_state = adapter_status_t.MODE_ADAPTING, [0.0, 0.777, 0.0]
    latest.status.flags = adapter_status_t.FLAG_MLP_FINETUNE_ON
    text = "\n".join(teleop.panel_lines(operator, latest, 7, "memq://"))
    for expected in ("u = [+0.000, +0.100, +0.000]", "status ESTOP", "v = [+0.000, +0.250, +0.000]",
                     "du now = [+0.000, +0.350, +0.000]", "tape 12 step 3", "mode ADAPTING", "MLP_FINETUNE_ON",
                     "v_ss = [+0.000, +0.777, +0.000]", "7 commands sent"):
        assert expected in text, (expected, text)


class Wire:
    """Every velocity_command_t on a URL, received on a background thread; also publishes."""

    def __init__(self, url: str):
        self.commands: list[velocity_command_t] = []
        self.lcm = lcm.LCM(url)
        self.lcm.subscribe(channels.OPERATOR_COMMAND,
                           lambda _c, data: self.commands.append(velocity_command_t.decode(data)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            handle_pending(self.lcm, 0.05)

    def wait_for(self, command: list[float], flags: int) -> velocity_command_t:
        """The first command received from now on that carries ``command`` and ``flags``."""
        start, deadline = len(self.commands), time.monotonic() + WALL_TIMEOUT_S
        while time.monotonic() < deadline:
            for message in self.commands[start:]:
                if np.allclose(message.command, command) and message.flags == flags:
                    return message
            time.sleep(0.02)
        last = self.commands[-1] if self.commands else None
        raise AssertionError(f"no command {command} flags {flags}; last {last and (last.command, last.flags)}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class Terminal:
    """The tool on the slave side of a pseudo-terminal; its screen output collected from the master side."""

    def __init__(self, argv: list[str]):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", TERMINAL_ROWS, TERMINAL_COLUMNS, 0, 0))
        self.master, self.output = master, bytearray()
        self.process = subprocess.Popen(argv, cwd=REPO_ROOT, env={**TEST_ENVIRONMENT, "TERM": "xterm"},
                                        stdin=slave, stdout=slave, stderr=slave, start_new_session=True)
        os.close(slave)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return  # the child closed the terminal
            if not data:
                return
            self.output += data

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def wait_for_screen(self, text: bytes) -> bool:
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while text not in self.output and time.monotonic() < deadline:
            time.sleep(0.05)
        return text in self.output

    def close(self) -> int | None:
        try:
            return self.process.wait(timeout=10.0)
        finally:
            if self.process.poll() is None:
                self.process.kill()
                self.process.wait(timeout=5.0)
            self._reader.join(timeout=2.0)
            os.close(self.master)


def _publish_state(wire: Wire, sequence: int, utime: int) -> None:
    state = robot_state_t()
    state.sequence, state.utime, state.vBody = sequence, utime, [0.4321, 0.0, 0.0]
    wire.lcm.publish(channels.ADAPTER_STATE, state.encode())


def test_keys_through_a_pty_reach_the_wire() -> None:
    url = private_url()
    require_multicast(url)
    wire = Wire(url)
    terminal = Terminal(python_module("tools.operate.teleop", "--lcm-url", url))
    try:
        assert terminal.wait_for_screen(b"cheetah-adapt teleop"), terminal.output[-2000:]
        wire.wait_for([0.0, 0.0, 0.0], 0)  # keepalive before any key
        _publish_state(wire, 1, 40_000)
        stamped = wire.wait_for([0.0, 0.0, 0.0], 0)
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while stamped.utime != 40_000 and time.monotonic() < deadline:  # answered with the state's robot time
            stamped = wire.wait_for([0.0, 0.0, 0.0], 0)
        assert stamped.utime == 40_000
        assert terminal.wait_for_screen(b"+0.432")  # the panel shows the state's v_x
        steps = [(b"w", [0.0, 0.1, 0.0], 0), (b"w", [0.0, 0.2, 0.0], 0), (UP_ARROW, [0.0, 0.3, 0.0], 0),
                 (b"a", [0.0, 0.3, 0.05], 0), (b"e", [-0.1, 0.3, 0.05], 0), (b"1", [-0.1, 0.3, 0.05], ADAPT),
                 (b"2", [-0.1, 0.3, 0.05], ADAPT | MLP), (b" ", [0.0, 0.0, 0.0], ADAPT | MLP),
                 (b"s", [0.0, -0.1, 0.0], ADAPT | MLP), (b"x", [0.0, 0.0, 0.0], ADAPT | MLP | ESTOP)]
        for keys, command, flags in steps:
            terminal.type(keys)
            message = wire.wait_for(command, flags)
            assert message.utime == 40_000  # stamped with the latest robot time seen
        assert terminal.wait_for_screen(b"E-STOP SENT")
        terminal.type(b"\x1b")  # Esc quits
        code = terminal.close()
    finally:
        if terminal.process.poll() is None:
            terminal.process.kill()
        wire.close()
    assert code == 0, terminal.output[-2000:]
    assert b"teleop: sent" in terminal.output
