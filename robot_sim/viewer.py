"""MuJoCo's passive viewer on the robot's own MjData: tracking camera, text overlay, display-rate sync.

The viewer window runs in its own thread (``mujoco.viewer.launch_passive``); the control loop calls
``LiveViewer.due()`` after a tick (one clock read) and, only when a frame is due at
``display_rate_hz`` of wall time, builds the overlay and calls ``show``. Without ``--viewer`` none of
this is built, so the loop is untouched. ``ViewedLink`` wraps the robot process's ``RobotLink``: it
shows each due published state and keeps the adapter's latest steady-state estimate (v̂ss) from
``adapter_status``, received on the link's own LCM handle.

The viewer needs a display. ``require_display`` refuses with one clear line when there is none
(GLFW would otherwise fail inside the viewer thread and leave the caller waiting).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t
from robot_sim.lcm_bridge import STATE_LAYOUT, EncodedState
from lcm_types.receiving import DecodingSubscriptions

DISPLAY_RATE_HZ = 30.0
CLOSE_WAIT_S = 5.0
CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 1.6, 135.0, -20.0
NO_DISPLAY_HINT = ("run it under a virtual display: xvfb-run -a -s '-screen 0 1280x720x24' <command>, "
                   "or render a video offscreen instead: python -m tools.operate.render")


class ViewerUnavailable(RuntimeError):
    """The viewer cannot open a window here; the message says why and what to do."""


@dataclass(frozen=True)
class Overlay:
    """What the viewer prints over the scene; commands and velocities are [wz rad/s, vx m/s, vy m/s]."""

    time_s: float
    command_operator: np.ndarray
    command_total: np.ndarray
    velocity: np.ndarray  # the state estimate
    velocity_steady_state: np.ndarray | None = None  # the adapter's v̂ss, None when no adapter answers


def _triple(values: np.ndarray | None) -> str:
    """'wz +0.00  vx +1.00  vy +0.00', or 'n/a' without values."""
    if values is None:
        return "n/a"
    wz, vx, vy = (float(v) for v in values)
    return f"wz {wz:+.2f}  vx {vx:+.2f}  vy {vy:+.2f}"


def overlay_columns(overlay: Overlay) -> tuple[str, str]:
    """The overlay as the viewer's two text columns (labels, values), one row per line."""
    rows = (("t (s)", f"{overlay.time_s:.2f}"), ("command u", _triple(overlay.command_operator)),
            ("executed u+du", _triple(overlay.command_total)), ("v (estimate)", _triple(overlay.velocity)),
            ("v_ss (adapter)", _triple(overlay.velocity_steady_state)))
    return "\n".join(label for label, _ in rows), "\n".join(value for _, value in rows)


def overlay_from_state(message: EncodedState, velocity_steady_state: np.ndarray | None) -> Overlay:
    """The overlay of one published robot_state_t."""
    values = message.values
    omega_world, velocity_body = STATE_LAYOUT.field(values, "omegaWorld"), STATE_LAYOUT.field(values, "vBody")
    velocity = np.array([omega_world[2], velocity_body[0], velocity_body[1]])
    return Overlay(message.utime / 1e6, np.array(STATE_LAYOUT.field(values, "command_operator")),
                   np.array(STATE_LAYOUT.field(values, "command_total")), velocity, velocity_steady_state)


def require_display(environ: dict | None = None) -> None:
    """Raise ViewerUnavailable unless a window can be opened (DISPLAY set and GLFW starts)."""
    environ = os.environ if environ is None else environ
    if not environ.get("DISPLAY") and not environ.get("WAYLAND_DISPLAY"):
        raise ViewerUnavailable(f"--viewer needs a display and DISPLAY is not set; {NO_DISPLAY_HINT}")
    try:
        import glfw
    except ImportError as error:
        raise ViewerUnavailable(f"--viewer needs the glfw package ({error}); pip install glfw") from error
    if not glfw.init():
        raise ViewerUnavailable(f"--viewer could not open display {environ.get('DISPLAY')!r} (GLFW failed to "
                                f"start); check the display, or {NO_DISPLAY_HINT}")


class LiveViewer:
    """A passive viewer window on ``model``/``data``, following ``track_body``, synced at a display rate."""

    def __init__(self, model, data, track_body: str = "trunk", display_rate_hz: float = DISPLAY_RATE_HZ,
                 clock: Callable[[], float] = time.monotonic):
        require_display()
        import mujoco
        import mujoco.viewer

        self._period_s, self._clock = 1.0 / display_rate_hz, clock
        self._next_frame_s = 0.0
        before = set(threading.enumerate())
        self._handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
        self._window_threads = set(threading.enumerate()) - before  # the viewer's own thread(s)
        with self._handle.lock():
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                self._handle.user_scn.flags[flag] = 0  # software GL draws several times faster without them
            camera = self._handle.cam
            camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            camera.trackbodyid = model.body(track_body).id
            camera.distance, camera.azimuth, camera.elevation = (CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG,
                                                                 CAMERA_ELEVATION_DEG)
        self._grid_position = mujoco.mjtGridPos.mjGRID_TOPLEFT
        self._font = mujoco.mjtFontScale.mjFONTSCALE_150

    def due(self) -> bool:
        """Whether a frame is due (the window still open and a display period passed since the last)."""
        return self._clock() >= self._next_frame_s and self._handle.is_running()

    def show(self, overlay: Overlay) -> None:
        """Put the overlay up and sync the window with the data (the only read of MjData)."""
        self._handle.set_texts((self._font, self._grid_position, *overlay_columns(overlay)))
        self._handle.sync()
        self._next_frame_s = self._clock() + self._period_s

    def close(self) -> None:
        """Close the window and wait for the viewer's thread to release GL (exiting before it can crash)."""
        self._handle.close()
        for thread in self._window_threads:
            thread.join(timeout=CLOSE_WAIT_S)


class ViewedLink:
    """A RobotLink that also shows each published state in the viewer when a frame is due."""

    def __init__(self, link, viewer: LiveViewer):
        self._link, self._viewer = link, viewer
        self._velocity_steady_state: np.ndarray | None = None
        self._status = DecodingSubscriptions(link.lcm, link.bad_input)
        self._status.subscribe(channels.ADAPTER_STATUS, adapter_status_t,
                               lambda message: np.array(message.velocity_steady_state), self._on_status)

    def _on_status(self, velocity_steady_state: np.ndarray) -> None:
        self._velocity_steady_state = velocity_steady_state

    def publish_state(self, message: EncodedState) -> None:
        """Publish, then show the state if a frame is due."""
        self._link.publish_state(message)
        if self._viewer.due():
            self._viewer.show(overlay_from_state(message, self._velocity_steady_state))

    def close(self) -> None:
        """Unsubscribe the status and close the link."""
        self._status.close()
        self._link.close()

    def __getattr__(self, name: str):
        return getattr(self._link, name)


def viewed_link_factory(link_factory: Callable[..., object], viewer: LiveViewer) -> Callable[..., ViewedLink]:
    """A link factory for RobotLoop whose links show their states in ``viewer``."""
    return lambda **callbacks: ViewedLink(link_factory(**callbacks), viewer)
