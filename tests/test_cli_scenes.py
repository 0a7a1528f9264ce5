"""`objnav scenes show` and the picture helpers on a hand-built room."""

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from objnav.cli import app
from objnav.sim.categories import CATEGORY_ID, goal_semantic_id
from objnav.sim.gltf_io import save_scene
from objnav.sim.pictures import category_color, colorize_semantic
from scenes_helpers import make_room_scene

runner = CliRunner()


def test_colorize_semantic_uses_the_category_colour() -> None:
    sem = np.array([[0, goal_semantic_id(0)], [CATEGORY_ID["wall"], goal_semantic_id(5)]], dtype=np.uint8)
    rgb = colorize_semantic(sem)
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    expected_chair = np.round(255 * np.array(category_color("chair")))
    np.testing.assert_array_equal(rgb[0, 1], expected_chair)
    np.testing.assert_array_equal(rgb[0, 0], [0, 0, 0])
    # The six goal colours are pairwise distinct, so a reader can tell them apart.
    goals = {tuple(colorize_semantic(np.array([[goal_semantic_id(g)]], dtype=np.uint8))[0, 0]) for g in range(6)}
    assert len(goals) == 6


def test_scenes_show_writes_a_png_for_a_glb(tmp_path: Path) -> None:
    scene = make_room_scene(objects=[("chair", (1.0, 3.0, 0.0), (1.5, 3.5, 0.9))])
    glb = tmp_path / "room.glb"
    save_scene(scene, glb)
    out = tmp_path / "pic" / "room.png"
    result = runner.invoke(app, ["scenes", "show", str(glb), "--out", str(out), "--start", "2,1,90",
                                 "--profile", "cpu"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "room" in result.output and "triangles" in result.output


def test_scenes_show_errors_are_clear(tmp_path: Path) -> None:
    missing = runner.invoke(app, ["scenes", "show", str(tmp_path / "nope.glb"), "--out", str(tmp_path / "a.png")])
    assert missing.exit_code == 2 and "nope.glb" in missing.output
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb at all")
    corrupt = runner.invoke(app, ["scenes", "show", str(bad), "--out", str(tmp_path / "a.png")])
    assert corrupt.exit_code == 2 and "bad.glb" in corrupt.output
    glb = tmp_path / "room.glb"
    save_scene(make_room_scene(), glb)
    pose = runner.invoke(app, ["scenes", "show", str(glb), "--out", str(tmp_path / "a.png"), "--start", "1,2"])
    assert pose.exit_code == 2 and "x,y,yaw_deg" in pose.output


def test_data_build_rejects_unknown_split(tmp_path: Path) -> None:
    result = runner.invoke(app, ["data", "build", "--root", str(tmp_path), "--split", "validation"])
    assert result.exit_code == 2 and "validation" in result.output


def test_scenes_frames_writes_a_row_and_names_a_missing_file(tmp_path: Path) -> None:
    glb = tmp_path / "room.glb"
    save_scene(make_room_scene(objects=[("chair", (1.0, 3.0, 0.0), (1.5, 3.5, 0.9))]), glb)
    out = tmp_path / "row.png"
    result = runner.invoke(app, ["scenes", "frames", str(glb), str(glb), "--out", str(out), "--profile", "cpu"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "2 frames" in result.output
    missing = runner.invoke(app, ["scenes", "frames", str(tmp_path / "nope.glb"), "--out", str(out)])
    assert missing.exit_code == 2 and "nope.glb" in missing.output
