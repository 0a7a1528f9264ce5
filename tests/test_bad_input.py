"""Bad input through the real CLI (or the real function): one ``error:`` line naming the
file or field, exit status 2, no traceback, nothing written.

One test per defect of the error-handling audit: overrides and config files that are not
YAML text, non-finite robot and sensor settings, a folder or an unknown split given as a
scene, a ``--start`` that is not a place to stand, a multi-line error cut to its first
line, and a segmenter weights file with malformed stored fields. Every input is small
and built in ``tmp_path``; nothing here builds a dataset.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import pytest
import torch
import typer

from failure_helpers import error_line, invoke
from objnav.cli.scenes_user import user_errors
from objnav.config import ConfigError
from objnav.sim.config import SimConfig
from objnav.sim.gltf_io import save_scene
from objnav.task.dataset import DatasetError, UnknownSplitError, split_spec
from objnav.task.robot_config import ActuationNoiseConfig, DepthNoiseConfig, PoseNoiseConfig
from objnav.train.config import load_config
from scenes_helpers import make_room_scene

REPO = Path(__file__).resolve().parents[1]
DRQ_POLICY = REPO / "models" / "drq_cpu.pt"
# Robot settings that are means (any finite sign); every other number is a scale, a
# variance or a standard deviation and must be >= 0 (the disparity constant > 0).
SIGNED_ROBOT_SETTINGS = {"forward_translation_mean_m", "forward_rotation_mean_rad", "turn_translation_mean_m",
                         "turn_rotation_mean_rad"}


def _numeric_fields(section: str, cls: type) -> list[tuple[str, int | None]]:
    """``(dotted name, tuple length or None)`` of every float setting of a config class."""
    out = []
    for f in dataclasses.fields(cls):
        hint = typing.get_type_hints(cls)[f.name]
        if hint is float:
            out.append((f"{section}.{f.name}", None))
        elif typing.get_origin(hint) is tuple and all(a is float for a in typing.get_args(hint)):
            out.append((f"{section}.{f.name}", len(typing.get_args(hint))))
    return out


ROBOT_NUMBERS = (_numeric_fields("robot.actuation", ActuationNoiseConfig) + _numeric_fields("robot.depth", DepthNoiseConfig)
                 + _numeric_fields("robot.pose", PoseNoiseConfig))


def _value(length: int | None, bad: str, good: float = 0.0) -> str:
    """A YAML value with ``bad`` in its first place (a list of ``length`` for a tuple setting)."""
    return bad if length is None else "[" + ", ".join([bad] + [str(good)] * (length - 1)) + "]"


# ---------------------------------------------------------------- 1, 2: overrides and config files
def test_an_override_that_is_not_yaml_names_the_override(tmp_path: Path) -> None:
    shown = invoke(["config", "show", "sim.width=[1"])
    assert shown.exit_code == 2
    line = error_line(shown)
    assert "override 'sim.width=[1'" in line and "not valid YAML" in line and "<unicode string>" not in line
    out = tmp_path / "run"
    trained = invoke(["train", "--agent", "drq", "--root", str(tmp_path / "data"), "--out", str(out), "--quiet",
                      "--no-tensorboard", "sim.width=[1"])
    assert trained.exit_code == 2 and "override 'sim.width=[1'" in error_line(trained)
    assert not out.exists() and not (tmp_path / "data").exists()


def test_a_config_file_that_is_not_utf8_or_not_yaml_names_the_file_and_line(tmp_path: Path) -> None:
    binary = tmp_path / "junk.yaml"
    binary.write_bytes(b"\x00\x01\x8f\xff" * 64)
    result = invoke(["config", "show", "--config", str(binary)])
    assert result.exit_code == 2
    line = error_line(result)
    assert line.startswith(f"error: {binary}: ") and "UTF-8" in line
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim:\n  width: [1, 2\n")
    result = invoke(["config", "show", "--config", str(bad)])
    assert result.exit_code == 2
    line = error_line(result)
    assert line.startswith(f"error: {bad}: not valid YAML: line 3") and "<unicode string>" not in line
    assert "from line 2, column 10" in line  # where the unclosed list began


# ---------------------------------------------------------------- 3, 4: non-finite settings
@pytest.mark.parametrize("dotted,length", ROBOT_NUMBERS, ids=[d for d, _ in ROBOT_NUMBERS])
def test_every_robot_number_refuses_nan_and_infinity(dotted: str, length: int | None) -> None:
    section, name = dotted.rsplit(".", 1)
    for bad in (".nan", ".inf", "-.inf"):
        override = f"{dotted}={_value(length, bad)}"
        with pytest.raises(ConfigError) as err:
            load_config("cpu", overrides=[override])
        line = str(err.value)
        assert f"override '{override}': {section}: {name} must be" in line and "finite" in line, line
        assert "\n" not in line
    # A mean may be negative; a scale or a spread may not.
    negative = [f"{dotted}={_value(length, '-0.01')}"]
    if name in SIGNED_ROBOT_SETTINGS:
        load_config("cpu", overrides=negative)
    else:
        with pytest.raises(ConfigError, match=f"{section}: {name} must be"):
            load_config("cpu", overrides=negative)


def test_robot_nan_through_the_cli_is_one_line() -> None:
    for override in ("robot.depth.disparity_std=.nan", "robot.depth.multiplier=.nan",
                     "robot.actuation.forward_rotation_mean_rad=.inf"):
        result = invoke(["config", "show", override])
        assert result.exit_code == 2, result.output
        assert f"override '{override}'" in error_line(result)


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(SimConfig)
                                  if typing.get_type_hints(SimConfig)[f.name] is float])
def test_a_sim_nan_blames_its_own_field(name: str) -> None:
    result = invoke(["config", "show", f"sim.{name}=.nan"])
    assert result.exit_code == 2
    line = error_line(result)
    assert line.startswith(f"error: override 'sim.{name}=.nan': sim: sim.{name} "), line
    assert line.endswith("got nan"), line


# ---------------------------------------------------------------- 5: a folder or an unknown split as a scene
def test_scenes_show_names_a_folder_and_an_unknown_split(tmp_path: Path) -> None:
    folder = tmp_path / "glbs"
    folder.mkdir()
    root, out = tmp_path / "data", tmp_path / "pic.png"
    result = invoke(["scenes", "show", str(folder), "--out", str(out), "--root", str(root)])
    assert result.exit_code == 2
    assert error_line(result).startswith(f"error: {folder}: a folder, not a scene")
    result = invoke(["scenes", "show", "user/house_1", "--out", str(out), "--root", str(root)])
    assert result.exit_code == 2
    assert error_line(result).startswith("error: unknown split 'user' (the dataset's splits: train, val, test")
    assert not out.exists() and not root.exists()
    # The type is the dataset's user error and still the ValueError that callers catch.
    with pytest.raises(UnknownSplitError) as err:
        split_spec("user")
    assert isinstance(err.value, DatasetError) and isinstance(err.value, ValueError) and err.value.field == "split"


# ---------------------------------------------------------------- 6: --start
def test_scenes_show_refuses_a_start_that_is_not_a_place_to_stand(tmp_path: Path) -> None:
    glb = tmp_path / "room.glb"  # interior [0, 4] x [0, 6], a chair at x 1-1.5, y 3-3.5
    save_scene(make_room_scene(objects=[("chair", (1.0, 3.0, 0.0), (1.5, 3.5, 0.9))]), glb)
    out = tmp_path / "pic" / "room.png"
    cases = {"nan,nan,0": "x, y and yaw_deg must be finite numbers",
             "1,1,inf": "x, y and yaw_deg must be finite numbers",
             "100,100,0": "(100, 100) is outside the house (x ",
             "1.25,3.25,0": "(1.25, 3.25) is off the navigable area"}
    for start, message in cases.items():
        result = invoke(["scenes", "show", str(glb), "--out", str(out), "--profile", "cpu", "--start", start])
        assert result.exit_code == 2, (start, result.output)
        line = error_line(result)
        assert line.startswith(f"error: --start '{start}': ") and message in line, line
    assert not out.parent.exists()
    good = invoke(["scenes", "show", str(glb), "--out", str(out), "--profile", "cpu", "--start", "2,1,90"])
    assert good.exit_code == 0, good.output
    assert out.is_file()


# ---------------------------------------------------------------- 7: the whole message on one line
def test_user_errors_keeps_every_line_of_a_multi_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(typer.Exit) as exited:
        with user_errors():
            raise ConfigError("ck.pt: weights do not fit the stored config: Error(s) in loading state_dict:\n"
                              "\tsize mismatch for actor.trunk.0.weight: shape [17, 50] in the file\n")
    assert exited.value.exit_code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert errors == ["error: ck.pt: weights do not fit the stored config: Error(s) in loading state_dict: "
                      "size mismatch for actor.trunk.0.weight: shape [17, 50] in the file"]


def test_eval_of_a_checkpoint_that_does_not_fit_its_config_names_a_tensor(tmp_path: Path) -> None:
    payload = torch.load(DRQ_POLICY, map_location="cpu", weights_only=True)
    payload["config"]["drq"]["hidden_dim"] = 17  # the stored weights are of another size
    ckpt = tmp_path / "shape_mismatch.pt"
    torch.save(payload, ckpt)
    out, root = tmp_path / "eval", tmp_path / "data"
    result = invoke(["eval", "--agent", "drq", "--checkpoint", str(ckpt), "--root", str(root), "--out", str(out),
                     "--quiet", "--episodes-per-scene", "1"])
    assert result.exit_code == 2
    line = error_line(result)
    assert str(ckpt) in line and "do not fit the stored config" in line
    reason = line.split("do not fit the stored config", 1)[1]
    assert "weight" in reason and "17" in reason, line  # the tensor and its size, not just a header
    assert not out.exists() and not root.exists()


# ---------------------------------------------------------------- 8: malformed stored fields of a segmenter
def _seg_weights(tmp_path: Path) -> dict:
    from objnav.perception.learned import save_weights
    from objnav.perception.network import MobileNetV3LRASPP, SegmenterArch
    from objnav.perception.records import TrainingRecord

    path = tmp_path / "good.pt"
    torch.manual_seed(0)
    record = TrainingRecord(houses=("h",), history=())
    save_weights(path, MobileNetV3LRASPP(SegmenterArch(width=0.5)).eval(), 5.0, record)
    return torch.load(path, map_location="cpu", weights_only=True)


@pytest.mark.parametrize("field,value", [
    ("depth_max_m", "far"), ("depth_max_m", float("nan")), ("depth_max_m", -1.0), ("depth_max_m", None),
    ("arch", "small"), ("state_dict", [1, 2]), ("record", "notes"), ("record.history", "long"),
    ("record.history[0]", {"epoch": 1}), ("record.houses", 3),
])
def test_perception_report_names_a_malformed_weights_field(tmp_path: Path, field: str, value: object) -> None:
    payload = _seg_weights(tmp_path)
    if field.startswith("record."):
        key = field.split(".")[1].split("[")[0]
        payload["record"][key] = [value] if field.endswith("[0]") else value
    elif value is None:
        del payload[field]
    else:
        payload[field] = value
    weights, out = tmp_path / "seg.pt", tmp_path / "report"
    torch.save(payload, weights)
    result = invoke(["perception", "report", "--weights", str(weights), "--out", str(out),
                     "--data", str(tmp_path / "data"), "--quiet"])
    assert result.exit_code == 2
    line = error_line(result)
    assert line.startswith(f"error: {weights}: field '{field}' must be "), line
    assert not out.exists() and not (tmp_path / "data").exists()
