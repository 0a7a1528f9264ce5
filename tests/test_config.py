"""The config system: profiles load, overrides apply, unknown keys are errors naming the key."""

from pathlib import Path

import pytest

from objnav.config import ConfigError, load_config


def test_profiles_load_with_their_resolutions() -> None:
    assert (load_config("cpu").sim.width, load_config("cpu").sim.height) == (160, 120)
    assert (load_config("paper").sim.width, load_config("paper").sim.height) == (640, 480)


def test_override_applies_and_is_typed() -> None:
    cfg = load_config("cpu", overrides=["sim.width=320", "task.allow_sliding=true"])
    assert cfg.sim.width == 320 and cfg.task.allow_sliding is True


def test_unknown_key_in_user_file_names_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "mine.yaml"
    bad.write_text("sim:\n  widht: 320\n")
    with pytest.raises(ConfigError, match=r"mine\.yaml.*sim\.widht"):
        load_config("cpu", config_file=bad)


def test_wrong_type_and_invalid_value_are_errors() -> None:
    with pytest.raises(ConfigError, match="sim.width"):
        load_config("cpu", overrides=["sim.width=wide"])
    with pytest.raises(ConfigError, match="success_protocol"):
        load_config("cpu", overrides=["task.success_protocol=maybe"])


def test_unknown_profile() -> None:
    with pytest.raises(ConfigError, match="unknown profile"):
        load_config("gpu")


def test_stored_configs_of_earlier_versions_upgrade() -> None:
    from objnav.config import to_dict, upgrade_stored

    stored = to_dict(load_config("cpu", overrides=["sim.width=96"]))
    del stored["robot"]  # written before the robot section existed ...
    stored["task"]["actuation_noise"] = False  # ... with the noise switches it replaced
    stored["task"]["odometry_noise"] = False
    upgraded = upgrade_stored(stored, "old.pt")
    assert upgraded == to_dict(load_config("cpu", overrides=["sim.width=96"]))
    stored["task"]["odometry_noise"] = True
    with pytest.raises(ConfigError, match=r"old\.pt.*task\.odometry_noise"):
        upgrade_stored(stored, "old.pt")
