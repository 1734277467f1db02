"""A scenario: robot, sensors, estimator, controller and disturbances, composed from YAML files.

`config/robot.yaml`, `config/estimator.yaml`, `config/controller.yaml` and `config/safety.yaml` hold the
base values;
a scenario file (`config/scenarios/*.yaml`) overrides any section. Every file is checked against
its dataclass on its own, so an unknown or mistyped key is reported with the file it is in.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Any

from robot_sim.disturbances import DisturbanceConfig
from robot_sim.linear_kf import EstimatorConfig
from robot_sim.locomotion import LocomotionConfig
from robot_sim.imu import ImuConfig
from robot_sim.robot_config import RobotConfig
from robot_sim.safety import SafetyConfig
from robot_sim.standup import FallConfig, StandUpConfig
from common.typed_config import from_mapping, read_yaml_mapping

CONFIG_DIR = pathlib.Path(__file__).resolve().parent.parent / "config"
BASE_FILES = {"robot": "robot.yaml", "estimator": "estimator.yaml", "locomotion": "controller.yaml",
              "safety": "safety.yaml"}


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything needed to build one simulated robot run."""

    control_dt_s: float = 0.002  # leg control and estimator period
    robot: RobotConfig = field(default_factory=RobotConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    locomotion: LocomotionConfig = field(default_factory=LocomotionConfig)
    stand_up: StandUpConfig = field(default_factory=StandUpConfig)
    fall: FallConfig = field(default_factory=FallConfig)
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)  # robot-side checker and e-stop damping


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Nested dict update: override's leaves win."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_scenario(path: str | pathlib.Path | None = None, config_dir: pathlib.Path = CONFIG_DIR,
                  overrides: dict[str, Any] | None = None) -> ScenarioConfig:
    """Base config files merged with an optional scenario file and in-code overrides."""
    raw: dict[str, Any] = {}
    for section, name in BASE_FILES.items():
        data = read_yaml_mapping(config_dir / name)
        from_mapping(type(getattr(ScenarioConfig(), section)), data, source=str(config_dir / name))
        raw[section] = data
    if path is not None:
        scenario = read_yaml_mapping(pathlib.Path(path))
        from_mapping(ScenarioConfig, _merge(raw, scenario), source=str(path))
        raw = _merge(raw, scenario)
    if overrides:
        raw = _merge(raw, overrides)
    return from_mapping(ScenarioConfig, raw, source=str(path or config_dir))
