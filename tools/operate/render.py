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
from dataclasses import dataclass, field

import numpy as np

DEFAULT_FPS = 30
DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 360
MARK_S = 1.0  # a kick or a command change stays marked this long
COMMAND_CHANGE_MPS = 1e-6  # a smaller change of any command component is no change
CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 1.5, 120.0, -18.0
KICK_ARROW_M_PER_NS = 0.12  # drawn arrow length per N s of impulse
MICROSECONDS_PER_SECOND = 1e6
# Software GL (Mesa llvmpipe, what EGL gives on a machine without a GPU) draws a 640x360 frame about
# 10x faster without multisampling, shadows and floor reflection (0.6 s -> 0.04-0.2 s on the 2-core VM).
OFFSCREEN_SAMPLES = 0
MACRO_BLOCK = 8  # frame sizes must be multiples of this (H.264 and yuv420p)
TEXT_COLOUR, KICK_COLOUR, COMMAND_COLOUR = (255, 255, 255), (255, 80, 60), (255, 210, 60)


@dataclass(frozen=True)
class Kick:
    """An impulse through the trunk at ``time_s`` (robot time), N s, in the world or the robot's heading frame."""

    time_s: float
    impulse_ns: tuple[float, float, float]
    frame: str = "world"  # "heading": x forward, y left at the moment it fires (robot_sim.disturbances)


@dataclass(frozen=True)
class Trajectory:
    """The pose of the robot over a run, per sample, and what to mark."""

    time_s: np.ndarray  # (N,) robot time, s
    trunk_position: np.ndarray  # (N, 3) world, m
    trunk_quat: np.ndarray  # (N, 4) w, x, y, z
    joint_angle: np.ndarray  # (N, 4, 3) rad, FR FL HR HL x ab/ad hip knee
    command: np.ndarray  # (N, 3) operator command [wz rad/s, vx m/s, vy m/s]
    kicks: tuple[Kick, ...] = field(default=())

    def frame_samples(self, fps: float) -> np.ndarray:
        """Index of the sample shown in each frame: frames every 1/fps s from the first sample to the last."""
        if self.time_s.size == 0:
            raise ValueError("the run has no samples to render")
        count = int(np.floor((self.time_s[-1] - self.time_s[0]) * fps + 1e-6)) + 1
        frame_times = self.time_s[0] + np.arange(count) / fps
        return np.clip(np.searchsorted(self.time_s, frame_times - 0.5e-6), 0, self.time_s.size - 1)

    @functools.cached_property
    def command_changes(self) -> list[tuple[float, np.ndarray]]:
        """(time, new command) of every change of the operator command."""
        steps = np.flatnonzero(np.abs(np.diff(self.command, axis=0)).max(axis=1) > COMMAND_CHANGE_MPS) + 1
        return [(float(self.time_s[i]), self.command[i]) for i in steps]

    def save(self, path: str | pathlib.Path) -> None:
        """Write the trajectory as NPZ (what ``--record`` reads)."""
        kicks = np.array([(k.time_s, *k.impulse_ns, k.frame == "heading") for k in self.kicks],
                         dtype=float).reshape(-1, 5)
        np.savez(path, time_s=self.time_s, trunk_position=self.trunk_position, trunk_quat=self.trunk_quat,
                 joint_angle=self.joint_angle, command=self.command, kicks=kicks)

    @classmethod
    def load(cls, path: str | pathlib.Path) -> "Trajectory":
        """Read a trajectory written by ``save``."""
        with np.load(path) as stored:
            missing = {"time_s", "trunk_position", "trunk_quat", "joint_angle", "command"} - set(stored.files)
            if missing:
                raise ValueError(f"{path}: not a pose record, missing {sorted(missing)} (write it with "
                                 f"PoseRecorder(...).trajectory().save(path))")
            kicks = tuple(Kick(float(row[0]), tuple(row[1:4]), "heading" if row[4] else "world")
                          for row in stored["kicks"]) if "kicks" in stored else ()
            return cls(stored["time_s"], stored["trunk_position"], stored["trunk_quat"], stored["joint_angle"],
                       stored["command"], kicks)


def scenario_kicks(scenario) -> tuple[Kick, ...]:
    """The impulses of a scenario config as kicks."""
    return tuple(Kick(float(event.time_s), tuple(float(v) for v in event.impulse_ns), event.frame)
                 for event in scenario.disturbances.impulses)


class PoseRecorder:
    """Collects the true pose of an in-process simulation, one sample per ``observe`` call."""

    def __init__(self, sim):
        self._plant, self._sim = sim.plant, sim
        self._rows: list[tuple] = []

    def observe(self, command) -> None:
        """Record the pose now and the operator command in force."""
        plant = self._plant
        qpos = plant.data.qpos
        self._rows.append((self._sim.time_s, qpos[plant.root_qpos:plant.root_qpos + 3].copy(),
                           qpos[plant.root_qpos + 3:plant.root_qpos + 7].copy(),
                           qpos[plant.joint_qpos].reshape(4, 3), np.asarray(command, dtype=float)))

    def trajectory(self) -> Trajectory:
        """The samples so far, with the scenario's kicks."""
        columns = list(zip(*self._rows)) if self._rows else [[]] * 5
        time_s, position, quat, joints, command = (np.asarray(c, dtype=float) for c in columns)
        return Trajectory(time_s, position.reshape(-1, 3), quat.reshape(-1, 4), joints.reshape(-1, 4, 3),
                          command.reshape(-1, 3), scenario_kicks(self._sim.scenario))


def trajectory_from_arrays(arrays: dict[str, np.ndarray], kicks: Sequence[Kick] = ()) -> Trajectory:
    """A trajectory from ``tools.operate.log_to_arrays`` arrays (``ground_truth.*`` and ``adapter_state.*``)."""
    if "ground_truth.joint_angle" not in arrays:
        raise ValueError("the log has no ground_truth pose: record it with the robot's --ground-truth "
                         "(tools.operate.launch --ground-truth), by a robot that publishes ground_truth_t.joint_angle")
    truth_time = arrays["ground_truth.utime"] / MICROSECONDS_PER_SECOND
    order = np.argsort(truth_time, kind="stable")
    truth_time = truth_time[order]
    command = np.zeros((truth_time.size, 3))
    if "adapter_state.utime" in arrays:
        state_time = arrays["adapter_state.utime"] / MICROSECONDS_PER_SECOND
        state_order = np.argsort(state_time, kind="stable")
        index = np.clip(np.searchsorted(state_time[state_order], truth_time, side="right") - 1, 0, None)
        command = arrays["adapter_state.command_operator"][state_order][index]
    return Trajectory(truth_time, arrays["ground_truth.position_world"][order], arrays["ground_truth.quat"][order],
                      arrays["ground_truth.joint_angle"][order].reshape(-1, 4, 3), command, tuple(kicks))


def read_log_trajectory(log_path: pathlib.Path, kicks: Sequence[Kick] = ()) -> Trajectory:
    """A trajectory from an lcm-logger log recorded with --ground-truth."""
    from lcm_types import channels
    from tools.operate.log_to_arrays import channel_arrays, read_log

    logs, first_utime = read_log(log_path, {channels.GROUND_TRUTH, channels.ADAPTER_STATE})
    arrays = {f"{channel}.{name}": array for channel, log in logs.items() if log.messages
              for name, array in channel_arrays(log, first_utime).items()}
    return trajectory_from_arrays(arrays, kicks)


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
