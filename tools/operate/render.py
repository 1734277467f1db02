"""Render a run to MP4 offscreen: tracking camera, kicks and command changes marked in the frames.

    python -m tools.operate.render LOG --out run.mp4 [--scenario config/scenarios/impulses_fig6.yaml]
    python -m tools.operate.render --record run.npz --out run.mp4        # an in-process record (PoseRecorder.save)
        [--fps 30] [--width 640] [--height 360] [--label TEXT]

A log must be recorded with the robot's ``--ground-truth``: ``ground_truth`` carries the true trunk
pose and joint angles (the full pose of the robot), ``adapter_state`` the operator command. Kicks
come from the scenario's impulses (``--scenario``, or the record's own), command changes from the
operator command; each is written into the frames for ``MARK_S`` after it happens, the kick also as
an arrow through the trunk. Frames are drawn by MuJoCo's offscreen ``Renderer`` (``MUJOCO_GL=egl``,
set here when unset) and encoded as H.264 by imageio-ffmpeg, which ships its own ffmpeg.
"""

from __future__ import annotations

import argparse
import functools
import os
import pathlib
import sys
from collections.abc import Iterator, Sequence

import numpy as np

from tools.operate.trajectory import Kick, Trajectory, read_log_trajectory, scenario_kicks

DEFAULT_FPS = 30
DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 360
MARK_S = 1.0  # a kick or a command change stays marked this long
CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 1.5, 120.0, -18.0
KICK_ARROW_M_PER_NS = 0.12  # drawn arrow length per N s of impulse
# Software GL (Mesa llvmpipe, what EGL gives on a machine without a GPU) draws a 640x360 frame about
# 10x faster without multisampling, shadows and floor reflection (0.6 s -> 0.04-0.2 s on the 2-core VM).
OFFSCREEN_SAMPLES = 0
MACRO_BLOCK = 8  # frame sizes must be multiples of this (H.264 and yuv420p)
TEXT_COLOUR, KICK_COLOUR, COMMAND_COLOUR = (255, 255, 255), (255, 80, 60), (255, 210, 60)


def _check_size(width: int, height: int) -> None:
    """Frame sizes the encoder takes unchanged."""
    if width % MACRO_BLOCK or height % MACRO_BLOCK or width <= 0 or height <= 0:
        raise ValueError(f"frame size {width}x{height}: width and height must be positive multiples of {MACRO_BLOCK}")


class FrameDrawer:
    """Draws frames of one trajectory: MuJoCo's offscreen renderer, tracking camera, marks burned in."""

    def __init__(self, model, root_qpos: int, joint_qpos: np.ndarray, width: int, height: int, label: str = ""):
        import mujoco

        _check_size(width, height)
        self._mujoco, self.model = mujoco, model
        self.data = mujoco.MjData(model)
        self._root_qpos, self._joint_qpos = root_qpos, joint_qpos
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        model.vis.quality.offsamples = OFFSCREEN_SAMPLES
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            self.renderer.scene.flags[flag] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = model.body("trunk").id
        self.camera.distance, self.camera.azimuth, self.camera.elevation = (CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG,
                                                                            CAMERA_ELEVATION_DEG)
        self.label = label

    def close(self) -> None:
        """Free the renderer's GL context."""
        self.renderer.close()

    def draw(self, trajectory: Trajectory, index: int) -> np.ndarray:
        """The RGB frame (height, width, 3) of sample ``index``."""
        mujoco, data = self._mujoco, self.data
        data.qpos[self._root_qpos:self._root_qpos + 3] = trajectory.trunk_position[index]
        data.qpos[self._root_qpos + 3:self._root_qpos + 7] = trajectory.trunk_quat[index]
        data.qpos[self._joint_qpos] = trajectory.joint_angle[index].ravel()
        mujoco.mj_forward(self.model, data)
        self.renderer.update_scene(data, camera=self.camera)
        t = float(trajectory.time_s[index])
        for kick in trajectory.kicks:
            if kick.time_s <= t < kick.time_s + MARK_S:
                self._add_arrow(trajectory, index, kick)
        return self._burn_text(self.renderer.render(), trajectory, index)

    def _add_arrow(self, trajectory: Trajectory, index: int, kick: Kick) -> None:
        """An arrow into the trunk along the kick (a heading-frame kick turned by the heading when it fired)."""
        mujoco, scene = self._mujoco, self.renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return
        yaw = 0.0
        if kick.frame == "heading":
            w, x, y, z = trajectory.trunk_quat[_nearest(trajectory, kick.time_s)]
            yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        c, s = np.cos(yaw), np.sin(yaw)
        jx, jy, jz = kick.impulse_ns
        direction = np.array([c * jx - s * jy, s * jx + c * jy, jz])
        length = KICK_ARROW_M_PER_NS * float(np.linalg.norm(direction))
        if length <= 0.0:
            return
        tip = trajectory.trunk_position[index]
        tail = tip - direction / np.linalg.norm(direction) * length
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.array([1.0, 0.3, 0.2, 1.0], dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, tail, tip)
        scene.ngeom += 1

    @staticmethod
    @functools.cache
    def _font(height_px: int):
        """PIL's built-in scalable font, sized to the frame."""
        from PIL import ImageFont

        return ImageFont.load_default(size=max(12, height_px // 24))

    def _burn_text(self, pixels: np.ndarray, trajectory: Trajectory, index: int) -> np.ndarray:
        """Time, command, label and the active marks written into the frame."""
        from PIL import Image, ImageDraw

        image = Image.fromarray(pixels)
        draw = ImageDraw.Draw(image)
        font = self._font(pixels.shape[0])
        t = float(trajectory.time_s[index])
        wz, vx, vy = trajectory.command[index]
        lines = [(self.label, TEXT_COLOUR)] if self.label else []
        lines.append((f"t {t:5.2f} s   command vx {vx:+.2f} vy {vy:+.2f} m/s  wz {wz:+.2f} rad/s", TEXT_COLOUR))
        lines += [(kick_text(k), KICK_COLOUR) for k in trajectory.kicks if k.time_s <= t < k.time_s + MARK_S]
        lines += [(f"COMMAND -> vx {c[1]:+.2f} vy {c[2]:+.2f} wz {c[0]:+.2f} at {when:.2f} s", COMMAND_COLOUR)
                  for when, c in trajectory.command_changes if when <= t < when + MARK_S]
        y = 4
        for text, colour in lines:
            draw.text((6, y), text, fill=colour, font=font, stroke_width=2, stroke_fill=(0, 0, 0))
            y += font.size + 4
        return np.asarray(image)


def kick_text(kick: Kick) -> str:
    """'KICK +4.5 N s lateral at 5 s' (or forward: the larger horizontal component)."""
    forward, lateral, _ = kick.impulse_ns
    along, value = ("lateral", lateral) if abs(lateral) >= abs(forward) else ("forward", forward)
    return f"KICK {value:+.1f} N s {along} at {kick.time_s:g} s"


def _drawer_for(label: str, width: int, height: int, scenario: str | None = None) -> FrameDrawer:
    """A frame drawer on the robot model of ``scenario`` (the base model when None)."""
    from robot_sim.plant import Plant
    from robot_sim.scenario import load_scenario

    config = load_scenario(scenario)
    plant = Plant(config.robot, config.disturbances.water_box, config.imu, np.random.default_rng(0))
    return FrameDrawer(plant.model, plant.root_qpos, plant.joint_qpos, width, height, label)


def frames(trajectories: Sequence[Trajectory], labels: Sequence[str], *, fps: float = DEFAULT_FPS,
           width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
           scenario: str | None = None) -> Iterator[np.ndarray]:
    """Frames of the trajectories side by side, on the first one's frame times (shorter runs hold their last)."""
    drawers = [_drawer_for(label, width, height, scenario) for label in labels]
    try:
        first = trajectories[0]
        for index in first.frame_samples(fps):
            t = first.time_s[index]
            row = [drawer.draw(trajectory, _nearest(trajectory, t))
                   for drawer, trajectory in zip(drawers, trajectories)]
            yield np.concatenate(row, axis=1)
    finally:
        for drawer in drawers:
            drawer.close()


def _nearest(trajectory: Trajectory, t: float) -> int:
    """Index of the last sample at or before ``t`` (the first when ``t`` is earlier)."""
    return int(np.clip(np.searchsorted(trajectory.time_s, t + 0.5e-6, side="right") - 1, 0, trajectory.time_s.size - 1))


def write_mp4(path: str | pathlib.Path, frame_iter: Iterator[np.ndarray], fps: float = DEFAULT_FPS) -> int:
    """Encode frames to an H.264 MP4; returns the number of frames written."""
    import imageio.v2 as imageio

    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with imageio.get_writer(str(path), fps=fps, codec="libx264", macro_block_size=MACRO_BLOCK,
                            ffmpeg_log_level="error", pixelformat="yuv420p") as writer:
        for frame in frame_iter:
            writer.append_data(frame)
            count += 1
    return count


def render(trajectories: Sequence[Trajectory], path: str | pathlib.Path, labels: Sequence[str] | None = None, *,
           fps: float = DEFAULT_FPS, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
           scenario: str | None = None) -> int:
    """Render one run, or several side by side, to ``path``; returns the frame count."""
    _check_size(width, height)
    labels = list(labels) if labels is not None else [""] * len(trajectories)
    return write_mp4(path, frames(trajectories, labels, fps=fps, width=width, height=height, scenario=scenario), fps)


def run(*, log: str | None, record: str | None, out: str, scenario: str | None, fps: float, width: int, height: int,
        label: str) -> int:
    """Read the run, render it, say what was written."""
    from robot_sim.scenario import load_scenario

    if record is not None:
        trajectory = Trajectory.load(record)
    else:
        trajectory = read_log_trajectory(pathlib.Path(log), scenario_kicks(load_scenario(scenario)) if scenario else ())
    count = render([trajectory], out, [label], fps=fps, width=width, height=height, scenario=scenario)
    print(f"wrote {out}: {count} frames, {width}x{height} at {fps:g} fps")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and render."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", nargs="?", default=None, help="lcm-logger log recorded with --ground-truth")
    parser.add_argument("--record", default=None, help="an in-process pose record (NPZ) instead of a log")
    parser.add_argument("--out", required=True, help="MP4 to write")
    parser.add_argument("--scenario", default=None, help="scenario YAML: its model and its impulses (kick marks)")
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS)
    parser.add_argument("--width", type=int, default=DEFAULT_WIDTH)
    parser.add_argument("--height", type=int, default=DEFAULT_HEIGHT)
    parser.add_argument("--label", default="", help="text written at the top of every frame")
    args = parser.parse_args(argv)
    if (args.log is None) == (args.record is None):
        parser.error("give either a LOG or --record NPZ")
    source = args.log or args.record
    if not pathlib.Path(source).is_file():
        parser.error(f"{source}: no such file")
    try:
        _check_size(args.width, args.height)
        return run(log=args.log, record=args.record, out=args.out, scenario=args.scenario, fps=args.fps,
                   width=args.width, height=args.height, label=args.label)
    except ValueError as error:
        parser.error(str(error))


if __name__ == "__main__":
    sys.exit(main())
