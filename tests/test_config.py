"""The config system: profiles load, overrides apply, unknown keys are errors naming the key."""

import json
from pathlib import Path

import pytest
import yaml

from objnav.config import ConfigError
from objnav.train.config import load_config

REPO = Path(__file__).resolve().parents[1]
# Settings with a fixed set of values (str enums) and the values each allows.
ENUM_SETTINGS = {
    "task.success_protocol": ("end", "stop"),
    "mapping.goal_channel": ("none", "first", "extra"),
    "drq.augmentation": ("shift", "flip", "grayscale", "rotate", "none"),
    "semexp.obs_dtype": ("uint8", "float16", "float32"),
    "train.pool": ("auto", "inline", "process"),
    "train.train_split": ("train", "val", "test"),
    "train.eval_split": ("train", "val", "test"),
}


def test_profiles_load_with_their_resolutions() -> None:
    assert (load_config("cpu").sim.width, load_config("cpu").sim.height) == (160, 120)
    assert (load_config("paper").sim.width, load_config("paper").sim.height) == (640, 480)


def test_override_applies_and_is_typed() -> None:
    from objnav.config import flatten, to_dict

    cfg = load_config("cpu", overrides=["sim.width=320", "task.allow_sliding=true"])
    assert cfg.sim.width == 320 and cfg.task.allow_sliding is True
    # Every other setting keeps the profile's value (a section is merged key by key, not replaced):
    # by hand, the keys the two overrides name and nothing else.
    mine, profile = flatten(to_dict(cfg)), flatten(to_dict(load_config("cpu")))
    assert sorted(k for k in profile if mine[k] != profile[k]) == ["sim.width", "task.allow_sliding"]
    assert set(mine) == set(profile)


def test_layers_profile_then_user_file_then_overrides(tmp_path: Path) -> None:
    from objnav.config import flatten, to_dict

    mine = tmp_path / "mine.yaml"
    mine.write_text("sim:\n  width: 200\n")
    profile = flatten(to_dict(load_config("cpu")))
    assert profile["sim.width"] == 160  # cpu.yaml's sim.width
    from_file = flatten(to_dict(load_config("cpu", config_file=mine)))
    assert from_file["sim.width"] == 200  # the file's value over the profile's
    assert sorted(k for k in profile if from_file[k] != profile[k]) == ["sim.width"]  # the file's one key only
    both = flatten(to_dict(load_config("cpu", config_file=mine, overrides=["sim.width=320"])))
    assert both["sim.width"] == 320  # the override is applied after the file: it wins
    assert sorted(k for k in profile if both[k] != profile[k]) == ["sim.width"]


def test_unknown_key_in_user_file_names_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "mine.yaml"
    bad.write_text("sim:\n  widht: 320\n")
    with pytest.raises(ConfigError, match=r"mine\.yaml: unknown config key 'sim\.widht', did you mean 'width'\?"):
        load_config("cpu", config_file=bad)
    with pytest.raises(ConfigError) as err:
        load_config("cpu", overrides=["drq.zzz=3"])
    assert "did you mean" not in str(err.value)  # nothing close: no guess


def test_wrong_type_and_invalid_value_are_errors() -> None:
    with pytest.raises(ConfigError, match="sim.width"):
        load_config("cpu", overrides=["sim.width=wide"])
    with pytest.raises(ConfigError, match="success_protocol"):
        load_config("cpu", overrides=["task.success_protocol=maybe"])


def test_unknown_profile() -> None:
    with pytest.raises(ConfigError, match="unknown profile"):
        load_config("gpu")


def test_the_body_lives_once_and_every_stage_reads_it(tmp_path: Path) -> None:
    from objnav.agents.registry import make_agent

    cfg = load_config("cpu", overrides=["embodiment.agent_radius_m=0.25", "embodiment.agent_height_m=1.2",
                                        "embodiment.success_distance_m=0.8", "embodiment.decision_interval=7"])
    agent = make_agent("frontier", cfg, 0)
    assert agent.planner.radius == 5  # ceil(0.25 / 0.05)
    assert agent.mapper.band_m == (0.1, 1.2) and agent.body.decision_interval == 7
    assert agent.policy.radius == 5 and agent.planner.body.success_distance_m == 0.8
    for old in ("sim.agent_radius_m=0.2", "planner.agent_radius_m=0.2", "task.success_distance_m=1.0",
                "mapping.obstacle_max_height_m=1.0", "agent.decision_interval=5", "drq.decision_interval_steps=5"):
        with pytest.raises(ConfigError, match="unknown config key '" + old.split("=")[0].replace(".", r"\.")
                           + ".*moved to 'embodiment"):
            load_config("cpu", overrides=[old])
    bad = tmp_path / "body.yaml"
    bad.write_text("embodiment:\n  radius_m: 0.2\n")
    with pytest.raises(ConfigError, match=r"body\.yaml.*embodiment\.radius_m"):
        load_config("cpu", config_file=bad)
    with pytest.raises(ConfigError, match="obstacle_min_height_m"):
        load_config("cpu", overrides=["embodiment.obstacle_min_height_m=0.9"])


def test_settings_of_older_versions_are_read_in_todays_layout() -> None:
    from objnav.config import flatten, to_dict, upgrade_legacy

    today = to_dict(load_config("cpu"))
    old = {k: dict(v) if isinstance(v, dict) else v for k, v in today.items() if k != "embodiment"}
    body = today["embodiment"]
    for key in ("agent_radius_m", "agent_height_m", "camera_height_m", "obstacle_min_height_m"):
        old["sim"][key] = body[key]
    for key in ("forward_step_m", "turn_angle_deg", "success_distance_m"):
        old["task"][key] = body[key]
    old["agent"]["decision_interval"] = body["decision_interval"]
    old["planner"].update(agent_radius_m=0.18, success_distance_m=1.0, collision_width_m=0.36)
    old["mapping"].update(obstacle_min_height_m=0.1, obstacle_max_height_m=0.88)
    old["drq"]["decision_interval_steps"] = 25
    assert flatten(upgrade_legacy(old)) == flatten(today)
    assert upgrade_legacy(today) == today  # today's layout passes through
    old["planner"]["success_distance_m"] = 0.9  # a copy that disagreed cannot be expressed now
    with pytest.raises(ConfigError, match=r"planner\.success_distance_m"):
        upgrade_legacy(old, source="old.pt")


def test_stored_configs_of_earlier_versions_upgrade() -> None:
    from objnav.config import to_dict, upgrade_stored
    from objnav.train.config import Config

    stored = to_dict(load_config("cpu", overrides=["sim.width=96"]))
    del stored["robot"]  # written before the robot section existed ...
    stored["task"]["actuation_noise"] = False  # ... with the noise switches it replaced
    stored["task"]["odometry_noise"] = False
    upgraded = upgrade_stored(stored, Config, "old.pt")
    assert upgraded == to_dict(load_config("cpu", overrides=["sim.width=96"]))
    stored["task"]["odometry_noise"] = True
    with pytest.raises(ConfigError, match=r"old\.pt.*task\.odometry_noise"):
        upgrade_stored(stored, Config, "old.pt")


def _setting(cfg, dotted: str):
    section, key = dotted.split(".")
    return getattr(getattr(cfg, section), key)


@pytest.mark.parametrize("dotted", sorted(ENUM_SETTINGS))
def test_enum_settings_take_their_values_and_name_them_when_wrong(dotted: str, tmp_path: Path) -> None:
    from objnav.config import to_dict

    allowed = ENUM_SETTINGS[dotted]
    for value in allowed:  # each value by override and by YAML file; stored as the plain string
        cfg = load_config("cpu", overrides=[f"{dotted}={value}"])
        assert _setting(cfg, dotted) == value and isinstance(_setting(cfg, dotted), str)
        section, key = dotted.split(".")
        stored = to_dict(cfg)[section][key]
        assert type(stored) is str and stored == value
        mine = tmp_path / "mine.yaml"
        mine.write_text(f"{section}:\n  {key}: {value}\n")
        assert _setting(load_config("paper", config_file=mine), dotted) == value
        assert yaml.safe_load(yaml.safe_dump(to_dict(cfg)))[section][key] == value
    mine.write_text(f"{section}:\n  {key}: sideways\n")
    for where, kwargs in (("override", {"overrides": [f"{dotted}=sideways"]}), ("mine.yaml", {"config_file": mine})):
        with pytest.raises(ConfigError) as err:
            load_config("cpu", **kwargs)
        line = str(err.value)
        assert "\n" not in line and where in line and f"'{dotted}'" in line and "'sideways'" in line
        assert f"must be one of {', '.join(allowed)}," in line


def _committed_configs() -> list[tuple[str, dict]]:
    """Every run config stored in results/ (run.json) and in the committed DrQ policy files."""
    import torch

    found = [(str(p.relative_to(REPO)), json.loads(p.read_text())["config"])
             for p in sorted((REPO / "results").rglob("run.json"))]
    policies = sorted((REPO / "models").glob("drq_cpu*.pt"))
    return found + [(str(p.relative_to(REPO)), torch.load(p, map_location="cpu", weights_only=True)["config"])
                    for p in policies]


def test_committed_run_configs_load_with_their_enum_values() -> None:
    from objnav.config import upgrade_stored
    from objnav.train.config import Config

    configs = _committed_configs()
    assert len(configs) >= 10
    for name, stored in configs:
        upgraded = upgrade_stored(stored, Config, name)
        for dotted in ENUM_SETTINGS:
            section, key = dotted.split(".")
            value = upgraded[section][key]
            assert type(value) is str and value in ENUM_SETTINGS[dotted], (name, dotted)
            if key in stored.get(section, {}):
                assert value == stored[section][key], (name, dotted)


def test_bounds_hold_at_their_edges_and_name_the_setting() -> None:
    from objnav.config import AT_LEAST_ONE, POSITIVE, UNIT_INTERVAL, Bounds

    half_open = Bounds(0, 1, hi_open=True)
    cases = [(AT_LEAST_ONE, 1, True), (AT_LEAST_ONE, 0.999, False), (POSITIVE, 0, False), (POSITIVE, 1e-12, True),
             (UNIT_INTERVAL, 0, True), (UNIT_INTERVAL, 1, True), (UNIT_INTERVAL, 1.001, False),
             (half_open, 0, True), (half_open, 1, False), (half_open, float("nan"), False)]
    for rule, value, holds in cases:
        assert rule.holds(value) is holds, (rule, value)
    assert [r.describe() for r in (AT_LEAST_ONE, POSITIVE, UNIT_INTERVAL, half_open, Bounds(hi=2))] == [
        ">= 1", "> 0", "in [0, 1]", "in [0, 1)", "<= 2"]
    for override, message in (("perception.train.lr=0", "perception.train.lr must be > 0, got 0.0"),
                              ("perception.train.lr=.nan", "perception.train.lr must be > 0, got nan"),
                              ("perception.train.color_jitter=1", "perception.train.color_jitter must be in [0, 1)"),
                              ("perception.train.crop_width=15", "perception.train.crop_width must be >= 16, got 15"),
                              ("perception.train.input_downsample=3", "input_downsample must be one of 1, 2, 4, got 3"),
                              ("perception.train.object_view_min_m=6", "object_view_min_m must be below object_view_max_m"),
                              ("perception.maskrcnn_min_score=1.5", "perception.maskrcnn_min_score must be in [0, 1]"),
                              ("train.processes=3", "train.processes (3) must be <= train.workers (2)"),
                              ("train.processes=-1", "train.processes must be >= 0, got -1"),
                              ("perception.train.device=gpu",
                               "perception.train.device must be cpu, cuda, cuda:N or mps, got 'gpu'")):
        with pytest.raises(ConfigError) as err:
            load_config("cpu", overrides=[override])
        assert message in str(err.value) and "\n" not in str(err.value), override
