"""Typed configuration: unknown or mistyped keys name the key and the file."""

import pytest

from robot_sim.scenario import ScenarioConfig, load_scenario
from common.typed_config import ConfigError, load_yaml


def test_base_configs_load_to_the_published_defaults():
    scenario = load_scenario()
    assert scenario == ScenarioConfig()


def test_unknown_key_names_the_key_and_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("locomotion:\n  mpc:\n    horizn: 12\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*locomotion\.mpc\.horizn"):
        load_scenario(path)


def test_mistyped_value_names_the_key(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("locomotion:\n  body_height_m: tall\n")
    with pytest.raises(ConfigError, match=r"typo\.yaml.*body_height_m.*float"):
        load_scenario(path)


def test_wrong_tuple_length_is_an_error(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text("locomotion:\n  swing_kp_npm: [700, 700]\n")
    with pytest.raises(ConfigError, match="swing_kp_npm.*3 entries"):
        load_scenario(path)


def test_missing_file_says_so(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_yaml(ScenarioConfig, tmp_path / "absent.yaml")


def test_scenario_overrides_one_section(tmp_path):
    path = tmp_path / "impulses.yaml"
    path.write_text("disturbances:\n  impulses:\n    - {time_s: 1.0, impulse_ns: [0, 4.5, 0]}\n")
    scenario = load_scenario(path)
    assert scenario.disturbances.impulses[0].impulse_ns == (0.0, 4.5, 0.0)
    assert scenario.locomotion == ScenarioConfig().locomotion
