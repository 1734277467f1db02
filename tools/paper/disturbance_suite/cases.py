"""Suite cases from config/suite.yaml, and each case's scenario overrides (load, push, kicks, friction, tilt).

A load is a point mass at an offset from the trunk CoM folded into the trunk (mass, CoM, inertia about
the new CoM by the parallel-axis theorem), as a payload strapped on the back would be to the base
controller that does not know it.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np

from common.typed_config import from_mapping, read_yaml_mapping
from robot_sim.constants import GRAVITY_MPS2
from robot_sim.robot_config import RobotConfig
from tools.pipeline.impulse_protocol import KICK_PHASE_STREAM, trot_period_s

SUITE_FILE = pathlib.Path(__file__).resolve().parents[3] / "config" / "suite.yaml"
CONTROL_TICK_S = 0.002  # the kick delays fall on the 2 ms control grid
# A tilt case is a slope proxy, so its IMU is a real one: its attitude's "down" follows gravity with this
# time constant (robot_sim.imu.ImuConfig), as an AHRS's tilt correction does. Set from what an AHRS does
# (settled well inside the 2 s start-up), not tuned on any case. Without it the IMU keeps the
# simulator's world frame, disagrees with its own accelerometer, and the estimate runs 0.08 m/s slow
# under a 4 deg pitch tilt at 1 m/s: the framework then answers an estimator bias, not the slope.
SLOPE_IMU_REFERENCE_S = 0.5
SPLITS = ("tuning", "validation")


@dataclass(frozen=True)
class Load:
    """A point mass (kg) at offset_m (m) from the trunk CoM, in the body frame."""

    mass_kg: float
    offset_m: tuple[float, float, float]


@dataclass(frozen=True)
class Push:
    """A constant force (N, heading frame at its start) from start_s for duration_s."""

    force_n: tuple[float, float]
    start_s: float
    duration_s: float


@dataclass(frozen=True)
class Kicks:
    """Impulses of impulse_ns (N s, heading frame) times each sign, at times_s plus a seeded phase delay."""

    impulse_ns: tuple[float, float]
    times_s: tuple[float, ...]
    signs: tuple[float, ...]


@dataclass(frozen=True)
class Tilt:
    """Gravity tilted by roll and pitch (deg), in the world frame."""

    roll_deg: float = 0.0
    pitch_deg: float = 0.0


@dataclass(frozen=True)
class Case:
    """One suite case: operating point, scored axis and its disturbances."""

    name: str
    family: str
    point: str
    axis: str  # "vx", "vy" or "wz": the error component scored "along the disturbance"
    load: Load | None = None
    push: Push | None = None
    kicks: Kicks | None = None
    friction: float | None = None
    tilt: Tilt | None = None


@dataclass(frozen=True)
class Split:
    """The seeds and cases of one split."""

    seeds: tuple[int, ...]
    cases: tuple[Case, ...]


@dataclass(frozen=True)
class SuiteConfig:
    """The whole suite file."""

    duration_s: float
    startup_s: float
    points: dict
    tuning: Split
    validation: Split

    def __post_init__(self) -> None:
        names = [case.name for split in (self.tuning, self.validation) for case in split.cases]
        if len(names) != len(set(names)):
            raise ValueError(f"suite case names must be unique, repeated: {sorted({n for n in names if names.count(n) > 1})}")
        if set(self.tuning.seeds) & set(self.validation.seeds):
            raise ValueError("tuning and validation must not share seeds")
        for case in self.tuning.cases + self.validation.cases:
            if case.point not in self.points or case.axis not in ("vx", "vy", "wz"):
                raise ValueError(f"case {case.name}: unknown point {case.point!r} or axis {case.axis!r}")


def load_suite(path: pathlib.Path = SUITE_FILE) -> SuiteConfig:
    """The suite file, checked (unknown keys, shared seeds, repeated names are errors)."""
    return from_mapping(SuiteConfig, read_yaml_mapping(path), source=str(path))


def folded_trunk(load: Load, robot: RobotConfig = RobotConfig()) -> dict:
    """The trunk's body section with the load folded in: mass, CoM and inertia about the new CoM."""
    body = robot.body
    mass, extra = body.mass_kg, load.mass_kg
    com0, offset = np.asarray(body.com_m, float), np.asarray(load.offset_m, float)
    com = (mass * com0 + extra * offset) / (mass + extra)
    ixx, iyy, izz, ixy, ixz, iyz = body.inertia
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    for m, at in ((mass, com0), (extra, offset)):
        d = at - com
        inertia = inertia + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    six = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return {"mass_kg": mass + extra, "com_m": com.tolist(), "inertia": [float(v) for v in six]}


def kick_delays(seed: int, count: int) -> list[float]:
    """A seeded delay within one trot cycle for each kick (s), on the control grid."""
    ticks = round(trot_period_s() / CONTROL_TICK_S)
    steps = np.random.default_rng([KICK_PHASE_STREAM, seed]).integers(0, ticks, count)
    return [int(k) * CONTROL_TICK_S for k in steps]


def scenario_overrides(case: Case, seed: int) -> dict:
    """The scenario overrides that realise a case's disturbances for one seed."""
    robot, disturbances = {}, {}
    events = []
    if case.load is not None:
        robot["body"] = folded_trunk(case.load)
    if case.friction is not None:
        robot["ground_friction"] = case.friction
    if case.push is not None:
        p = case.push
        events.append({"time_s": p.start_s, "impulse_ns": [p.force_n[0] * p.duration_s, p.force_n[1] * p.duration_s, 0.0],
                       "frame": "heading", "duration_s": p.duration_s})
    if case.kicks is not None:
        k = case.kicks
        for t, sign, delay in zip(k.times_s, k.signs, kick_delays(seed, len(k.times_s))):
            events.append({"time_s": round(t + delay, 6), "impulse_ns": [sign * k.impulse_ns[0], sign * k.impulse_ns[1], 0.0],
                           "frame": "heading"})
    if events:
        disturbances["impulses"] = sorted(events, key=lambda e: e["time_s"])
    if case.tilt is not None:
        roll, pitch = math.radians(case.tilt.roll_deg), math.radians(case.tilt.pitch_deg)
        g = GRAVITY_MPS2 * np.array([math.sin(pitch) * math.cos(roll), -math.sin(roll), -math.cos(pitch) * math.cos(roll)])
        disturbances["gravity"] = {"enabled": True, "base_mps2": g.tolist(), "amplitude_mps2": [0.0, 0.0, 0.0]}
    overrides = {"imu": {"attitude_reference_s": SLOPE_IMU_REFERENCE_S}} if case.tilt is not None else {}
    if robot:
        overrides["robot"] = robot
    if disturbances:
        overrides["disturbances"] = disturbances
    return overrides
