"""Video and viewer: tools.operate.render writes the frames it should, a ground-truth log holds the pose, and
--viewer refuses cleanly without a display."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys
from unittest import mock

import imageio.v2 as imageio
import lcm
import numpy as np
import pytest

from lcm_types import channels
from lcm_types.cheetah_lcm import adapter_status_t, robot_state_t
from robot_sim.lcm_bridge import RobotLink, encoded_from_message, ground_truth_message
from robot_sim.simulation import build_simulation
from robot_sim.viewer import LiveViewer, ViewedLink, ViewerUnavailable, overlay_columns, require_display
from tools.operate.launch import part_commands
from tools.operate.trajectory import Kick, PoseRecorder, Trajectory, read_log_trajectory

ROOT = pathlib.Path(__file__).resolve().parent.parent
RECORD_S, FPS, WIDTH, HEIGHT = 0.5, 10, 320, 184
KICK_AT_S = 0.2


def _environment(**changes: str | None) -> dict[str, str]:
    """This environment for a tool subprocess, with ``changes`` (None removes a variable)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    for name, value in changes.items():
        env.pop(name, None) if value is None else env.__setitem__(name, value)
    return env


@pytest.fixture(scope="module")
def short_record() -> Trajectory:
    """Half a second of trotting in process, the pose sampled every tick, one kick marked at 0.2 s."""
    sim = build_simulation(seed=0)
    sim.reset()
    recorder = PoseRecorder(sim)
    command = [0.0, 0.5, 0.0]
    recorder.observe(command)
    for _ in range(round(RECORD_S / sim.control_dt)):
        sim.step(command)
        recorder.observe(command)
    return dataclasses.replace(recorder.trajectory(), kicks=(Kick(KICK_AT_S, (0.0, 4.5, 0.0), "heading"),))


def _kick_red_pixels(frame: np.ndarray) -> int:
    """Pixels of the kick mark's red (text and arrow)."""
    red, green, blue = (frame[..., channel].astype(int) for channel in range(3))
    return int(((red > 200) & (green < 130) & (blue < 120)).sum())


def test_render_writes_one_frame_per_period_of_the_size_asked(short_record: Trajectory, tmp_path: pathlib.Path):
    record, video = tmp_path / "record.npz", tmp_path / "run.mp4"
    short_record.save(record)
    result = subprocess.run([sys.executable, "-m", "tools.operate.render", "--record", str(record), "--out", str(video),
                             "--fps", str(FPS), "--width", str(WIDTH), "--height", str(HEIGHT), "--label", "test"],
                            cwd=ROOT, env=_environment(), capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    frames = [frame for frame in imageio.get_reader(str(video))]
    assert len(frames) == round(RECORD_S * FPS) + 1  # frames at 0, 0.1, ..., 0.5 s
    assert all(frame.shape == (HEIGHT, WIDTH, 3) for frame in frames)
    assert frames[0].std() > 10.0  # a scene, not a blank frame
    before, after = frames[round(KICK_AT_S * FPS) - 1], frames[round(KICK_AT_S * FPS) + 1]
    assert _kick_red_pixels(after) > _kick_red_pixels(before) + 50  # the kick is marked once it happened


def test_frame_samples_are_every_period_from_first_to_last_sample():
    time_s = np.arange(501) * 0.002  # 0 .. 1 s at 500 Hz
    trajectory = Trajectory(time_s, np.zeros((501, 3)), np.tile([1.0, 0, 0, 0], (501, 1)), np.zeros((501, 4, 3)),
                            np.zeros((501, 3)))
    assert trajectory.frame_samples(10.0).tolist() == list(range(0, 501, 50))


def test_command_changes_are_found_where_the_command_steps():
    time_s = np.arange(5) * 0.5
    command = np.array([[0, 0.5, 0], [0, 0.5, 0], [0, 1.0, 0], [0, 1.0, 0], [0.3, 1.0, 0]])
    trajectory = Trajectory(time_s, np.zeros((5, 3)), np.zeros((5, 4)), np.zeros((5, 4, 3)), command)
    assert [when for when, _ in trajectory.command_changes] == [1.0, 2.0]


def test_a_ground_truth_log_gives_back_the_simulated_pose(tmp_path: pathlib.Path):
    sim = build_simulation(seed=0)
    sim.reset()
    log_path, poses = tmp_path / "truth.lcmlog", []
    event_log = lcm.EventLog(str(log_path), "w", overwrite=True)
    for tick in range(5):
        sim.step([0.0, 0.5, 0.0])
        truth = sim.ground_truth()
        poses.append(sim.plant.data.qpos.copy())
        message = ground_truth_message(truth, tick * 2000, tick, np.zeros(3), np.zeros(3), np.zeros(3))
        event_log.write_event(tick * 2000, channels.GROUND_TRUTH, message.encode())
    event_log.close()
    trajectory = read_log_trajectory(log_path)
    plant = sim.plant
    expected = np.array(poses)
    np.testing.assert_allclose(trajectory.trunk_position, expected[:, plant.root_qpos:plant.root_qpos + 3])
    np.testing.assert_allclose(trajectory.trunk_quat, expected[:, plant.root_qpos + 3:plant.root_qpos + 7])
    np.testing.assert_allclose(trajectory.joint_angle.reshape(5, 12), expected[:, plant.joint_qpos])


def test_render_refuses_a_frame_size_the_encoder_would_change(short_record: Trajectory, tmp_path: pathlib.Path):
    record = tmp_path / "record.npz"
    short_record.save(record)
    result = subprocess.run([sys.executable, "-m", "tools.operate.render", "--record", str(record), "--out",
                             str(tmp_path / "x.mp4"), "--width", "321"], cwd=ROOT, env=_environment(),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "multiples of 8" in result.stderr


def test_require_display_says_how_to_run_without_one():
    with pytest.raises(ViewerUnavailable, match="DISPLAY is not set.*xvfb-run"):
        require_display({})


@pytest.mark.parametrize("argv", [
    ["robot_sim.robot_process", "--viewer", "--duration", "0.1", "--mode", "fast"],
    ["tools.operate.watch", "--viewer", "--duration", "0.1"],
])
def test_viewer_flag_refuses_without_a_display(argv: list[str]):
    result = subprocess.run([sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, timeout=60,
                            env=_environment(DISPLAY=None, WAYLAND_DISPLAY=None))
    output = result.stdout + result.stderr
    assert result.returncode in (1, 2), output  # robot: start-up failure (2); watch: SystemExit with the reason (1)
    assert "needs a display" in output and "xvfb-run" in output
    assert "Traceback" not in output


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run not installed (apt-get install xvfb)")
def test_viewer_opens_under_xvfb_and_shows_the_overlay(tmp_path: pathlib.Path):
    screenshot = tmp_path / "viewer.png"
    result = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x720x24", sys.executable, "-m", "tools.operate.watch",
                             "--viewer", "--duration", "0.3", "--screenshot", str(screenshot)],
                            cwd=ROOT, env=_environment(), capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    image = imageio.imread(screenshot)
    assert image.shape[0] >= 200 and image.shape[1] >= 300  # the viewer window, cropped out of the screen
    assert image[..., :3].std() > 10.0


def test_a_saved_record_loads_back_with_its_kicks(short_record: Trajectory, tmp_path: pathlib.Path):
    short_record.save(tmp_path / "record.npz")
    loaded = Trajectory.load(tmp_path / "record.npz")
    assert loaded.kicks == short_record.kicks
    np.testing.assert_array_equal(loaded.joint_angle, short_record.joint_angle)


def test_loading_an_npz_that_is_not_a_record_says_what_is_missing(tmp_path: pathlib.Path):
    np.savez(tmp_path / "other.npz", time_s=np.zeros(3))
    with pytest.raises(ValueError, match="not a pose record, missing"):
        Trajectory.load(tmp_path / "other.npz")


def test_viewed_link_shows_only_due_states_with_the_adapters_estimate():
    memq = lcm.LCM("memq://")
    heard: list[bytes] = []
    memq.subscribe(channels.ADAPTER_STATE, lambda _channel, data: heard.append(data))
    viewer = mock.create_autospec(LiveViewer, instance=True)
    viewer.due.side_effect = [False, True]
    link = ViewedLink(RobotLink("memq://", on_operator=lambda _: None, on_tape=lambda _: None, lcm_handle=memq), viewer)
    status = adapter_status_t()
    status.velocity_steady_state = [0.1, 0.9, -0.2]
    memq.publish(channels.ADAPTER_STATUS, status.encode())
    link.handle(0.0)
    for utime in (2000, 4000):
        state = robot_state_t()
        state.utime, state.command_operator, state.vBody = utime, [0.0, 1.0, 0.0], [0.95, 0.05, 0.0]
        link.publish_state(encoded_from_message(state))
    link.handle(0.0)
    assert len(heard) == 2  # every state is published, shown or not
    [(overlay,), _] = viewer.show.call_args_list[0]
    assert viewer.show.call_count == 1  # only the due state is shown
    assert overlay.time_s == pytest.approx(0.004)
    np.testing.assert_allclose(overlay.velocity_steady_state, [0.1, 0.9, -0.2])
    labels, values = overlay_columns(overlay)
    assert "v_ss (adapter)" in labels and "vx +0.90" in values and "vx +0.95" in values
    link.close()


def test_launch_passes_viewer_to_the_robot_only():
    commands = part_commands(timeline="t.yaml", mode="lockstep", duration_s=1.0, lcm_url="memq://", policy="mpc",
                             policy_config=None, scenario=None, seed=0, profile=None, ground_truth=False,
                             adapter=True, viewer=True)
    assert "--viewer" in commands["robot"]
    assert all("--viewer" not in argv for name, argv in commands.items() if name != "robot")
