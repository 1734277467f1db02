"""The pose of a run to render: from an in-process simulation, an lcm-logger log or a saved record."""

from __future__ import annotations

import functools
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

COMMAND_CHANGE_MPS = 1e-6  # a smaller change of any command component is no change
MICROSECONDS_PER_SECOND = 1e6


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
