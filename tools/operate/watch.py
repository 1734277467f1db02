"""Watch the robot: stand up, walk a scripted command sequence, print tracking, plot and render.

    python -m tools.operate.watch --plot out/watch.png --render out/watch_render.png
    python -m tools.operate.watch --viewer [--screenshot docs/viewer.png]     # MuJoCo's viewer (needs a display)

The default script trots in place, walks forward, sideways, turns and stops. `--timeline FILE`
takes a YAML list of `{t: seconds, command: [wz, vx, vy]}` entries instead. `--viewer` shows the
walk in real time in MuJoCo's passive viewer (``robot_sim/viewer.py``), command and estimate overlaid (no adapter
runs here, so v_ss reads n/a); `--screenshot PATH` grabs the X display at the end of the walk.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import yaml

from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from robot_sim.viewer import LiveViewer, Overlay, ViewerUnavailable, require_display

DEFAULT_SCRIPT = (  # (start time s, [wz rad/s, vx m/s, vy m/s])
    (0.0, (0.0, 0.0, 0.0)), (1.0, (0.0, 0.5, 0.0)), (3.0, (0.0, 1.0, 0.0)), (5.0, (0.0, 0.3, 0.4)),
    (7.0, (0.6, 0.6, 0.0)), (9.0, (0.0, -0.4, 0.0)), (11.0, (0.0, 0.0, 0.0)),
)
DURATION_S = 12.0
LABELS = ("yaw rate (rad/s)", "forward v_x (m/s)", "lateral v_y (m/s)")


def load_timeline(path: str | None) -> tuple[tuple[float, tuple[float, float, float]], ...]:
    """A timed command list from YAML, or the default script."""
    if path is None:
        return DEFAULT_SCRIPT
    entries = yaml.safe_load(pathlib.Path(path).read_text())
    try:
        return tuple((float(e["t"]), tuple(float(v) for v in e["command"])) for e in entries)
    except (TypeError, KeyError, ValueError) as error:
        raise SystemExit(f"{path}: each entry needs 't' (s) and 'command' [wz, vx, vy]: {error}") from error


def command_at(timeline, t: float) -> np.ndarray:
    """The command in force at time t."""
    current = timeline[0][1]
    for start, command in timeline:
        if t >= start:
            current = command
    return np.array(current, dtype=float)


def run(duration_s: float = DURATION_S, seed: int = 0, scenario: str | None = None, timeline: str | None = None,
        plot: str | None = None, render: str | None = None, viewer: bool = False,
        screenshot: str | None = None) -> dict:
    """Walk the script; return the per-phase tracking summary."""
    script = load_timeline(timeline)
    if viewer:
        _require_display()
    sim = build_simulation(load_scenario(scenario), seed)
    sim.reset()
    window = _open_viewer(sim) if viewer else None
    try:
        data = _walk(sim, script, duration_s, window)
        if screenshot and window is not None:
            grab_display(screenshot)
    finally:
        if window is not None:
            window.close()
    summary = _summarise(data, script)
    if plot:
        _plot(data, plot)
    if render:
        _render(sim, render)
    return {"fell": sim.fall, "phases": summary}


def _walk(sim, script, duration_s: float, window) -> np.ndarray:
    """Step the simulation through the script; one row of command, estimate and truth per tick."""
    rows = []
    started_s, start_robot_s = time.monotonic(), sim.time_s
    for _ in range(int(round(duration_s / sim.control_dt))):
        command = command_at(script, sim.time_s)
        state = sim.step(command)
        truth = sim.ground_truth()
        est = state.estimate
        velocity = (est.omega_world[2], *est.velocity_body[:2])
        rows.append((state.time_s, *command, *velocity, truth.omega_world_rps[2], *truth.velocity_body_mps[:2]))
        if window is not None and window.due():
            window.show(Overlay(state.time_s, command, state.command_total, np.array(velocity)))
            time.sleep(max(0.0, state.time_s - start_robot_s - (time.monotonic() - started_s)))  # real time
        if sim.fallen:
            print(f"FELL at t = {state.time_s:.2f} s: {sim.fall}")
            break
    return np.array(rows)


def _require_display() -> None:
    """Exit with the reason when the viewer cannot open a window here."""
    try:
        require_display()
    except ViewerUnavailable as error:
        raise SystemExit(f"watch: {error}") from error


def _open_viewer(sim):
    """MuJoCo's viewer on the simulation; exits with the reason when there is no display."""
    try:
        return LiveViewer(sim.plant.model, sim.plant.data)
    except ViewerUnavailable as error:
        raise SystemExit(f"watch: {error}") from error


def grab_display(path: str) -> None:
    """A PNG of the X display cropped to what is drawn (the viewer window), grabbed by imageio-ffmpeg's ffmpeg."""
    import imageio_ffmpeg
    from PIL import Image

    display = os.environ.get("DISPLAY")
    if not display:
        raise SystemExit("watch: --screenshot needs an X display (DISPLAY is not set)")
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "x11grab", "-i", display,
                    "-frames:v", "1", path], check=True, timeout=30)
    with Image.open(path) as screen:
        drawn = screen.convert("RGB")
    drawn.crop(drawn.getbbox() or (0, 0, *drawn.size)).save(path)  # the bare screen around the window is black
    print(f"wrote {path}")


def _summarise(data: np.ndarray, script) -> list[dict]:
    """Print and return the mean absolute tracking error of the true velocity in each command phase."""
    phases = []
    ends = [start for start, _ in script[1:]] + [data[-1, 0] + 1e-9]
    for (start, command), end in zip(script, ends):
        keep = (data[:, 0] >= start + 0.5) & (data[:, 0] < end)
        if not keep.any():
            continue
        error = np.abs(data[keep, 7:10] - data[keep, 1:4]).mean(axis=0)
        phases.append({"start_s": start, "command": list(command), "mae": error.round(3).tolist()})
        print(f"t {start:5.1f}-{end:5.1f} s  cmd wz {command[0]:+.2f} vx {command[1]:+.2f} vy {command[2]:+.2f}  "
              f"MAE wz {error[0]:.3f} vx {error[1]:.3f} vy {error[2]:.3f}")
    return phases


def _plot(data: np.ndarray, path: str) -> None:
    """Commanded, estimated and true velocity against time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for axis, (ax, label) in enumerate(zip(axes, LABELS)):
        ax.plot(data[:, 0], data[:, 7 + axis], color="tab:orange", lw=1.0, label="true")
        ax.plot(data[:, 0], data[:, 4 + axis], color="tab:blue", lw=0.8, alpha=0.8, label="estimated")
        ax.plot(data[:, 0], data[:, 1 + axis], color="black", lw=1.5, ls="--", label="command")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", ncol=3)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle("Mini Cheetah convex MPC trot: command, state estimate and ground truth")
    figure.tight_layout()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    print(f"wrote {path}")


def _render(sim, path: str) -> None:
    """An offscreen render of the robot's final pose (MUJOCO_GL=egl or osmesa)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    import matplotlib.image

    model, data = sim.plant.model, sim.plant.data
    camera = mujoco.MjvCamera()
    camera.lookat[:] = data.qpos[:3]
    camera.distance, camera.azimuth, camera.elevation = 1.3, 135.0, -20.0
    with mujoco.Renderer(model, height=540, width=960) as renderer:
        renderer.update_scene(data, camera=camera)
        pixels = renderer.render()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, pixels)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=DURATION_S)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--timeline", default=None, help="YAML list of {t, command}")
    parser.add_argument("--plot", default=None, help="PNG of command, estimate and truth")
    parser.add_argument("--render", default=None, help="PNG render of the robot (offscreen)")
    parser.add_argument("--viewer", action="store_true", help="show the walk in MuJoCo's viewer (needs a display)")
    parser.add_argument("--screenshot", default=None, help="with --viewer: PNG of the display at the end")
    args = parser.parse_args(argv)
    if args.screenshot and not args.viewer:
        parser.error("--screenshot needs --viewer")
    result = run(args.duration, args.seed, args.scenario, args.timeline, args.plot, args.render, args.viewer,
                 args.screenshot)
    return 1 if result["fell"] else 0


if __name__ == "__main__":
    sys.exit(main())
