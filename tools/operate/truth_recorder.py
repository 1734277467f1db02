"""Records the true planar velocity (``ground_truth``) and the operator command (``adapter_state``) over LCM."""

from __future__ import annotations

import threading

import lcm
import numpy as np

from lcm_types import channels, wire
from lcm_types.cheetah_lcm import ground_truth_t, robot_state_t
from lcm_types.receiving import handle_pending

MICROSECONDS_PER_SECOND = 1_000_000


class TruthRecorder:
    """True [wz, vx, vy] (``ground_truth``) and the operator command (``adapter_state``) by robot time."""

    def __init__(self, url: str):
        self.truth: dict[int, tuple[float, float, float]] = {}
        self.command: dict[int, tuple[float, float, float]] = {}
        self._lcm = lcm.LCM(url)
        self._lcm.subscribe(channels.GROUND_TRUTH, self._on_truth)
        self._lcm.subscribe(channels.ADAPTER_STATE, self._on_state)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="impulse-recorder", daemon=True)
        self._thread.start()

    def _on_truth(self, _channel: str, data: bytes) -> None:
        message, _ = wire.decode_or_none(ground_truth_t, data)
        if message is not None:
            vx, vy = message.velocity_body[0], message.velocity_body[1]
            self.truth[message.utime] = (message.angular_velocity_world[2], vx, vy)

    def _on_state(self, _channel: str, data: bytes) -> None:
        message, _ = wire.decode_or_none(robot_state_t, data)
        if message is not None:
            self.command[message.utime] = tuple(message.command_operator)

    def _serve(self) -> None:
        while not self._stop.is_set():
            handle_pending(self._lcm, 0.05)

    def close(self) -> dict[str, np.ndarray]:
        """Stop; ``time_s``, ``true_*`` and ``u_*`` on the ticks both channels were seen."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        ticks = sorted(set(self.truth) & set(self.command))
        truth = np.array([self.truth[t] for t in ticks]).reshape(-1, 3)
        command = np.array([self.command[t] for t in ticks]).reshape(-1, 3)
        arrays = {"time_s": np.array(ticks, dtype=float) / MICROSECONDS_PER_SECOND}
        for index, name in enumerate(("wz", "vx", "vy")):
            arrays[f"true_{name}"], arrays[f"u_{name}"] = truth[:, index], command[:, index]
        return arrays
