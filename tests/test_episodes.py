"""Episode files in Habitat's ObjectNav layout: conversion, round trip, validation, sampling."""

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from objnav.task.episodes import (
    Episode,
    EpisodeFileError,
    GoalObject,
    ViewPoint,
    from_habitat_position,
    heading_to_quaternion,
    load_episodes,
    quaternion_to_heading,
    save_episodes,
    save_split,
    to_habitat_position,
)


def make_episode(eid: str = "a_0000", category: str = "chair", heading: float = 0.3) -> Episode:
    goal = GoalObject(
        object_id=7,
        object_name="chair_7",
        object_category=category,
        position=(1.0, 2.0, 0.45),
        view_points=(ViewPoint((1.5, 2.0, 0.0), math.pi, 0.75),),
        room_id="0",
        room_name="kitchen",
    )
    return Episode(eid, "val/a.glb", (3.0, -1.5, 0.0), heading, category, 2.5, 2.0, 7, (goal,))


def test_position_conversion_is_x_z_minus_y() -> None:
    assert to_habitat_position((1.0, 2.0, 3.0)) == [1.0, 3.0, -2.0]
    assert from_habitat_position([1.0, 3.0, -2.0]) == (1.0, 2.0, 3.0)


def test_known_quaternions_to_heading() -> None:
    # Identity: Habitat's agent faces -Z, which is our +y: heading pi/2.
    assert quaternion_to_heading([0, 0, 0, 1]) == pytest.approx(math.pi / 2)
    # 90 deg about +Y turns -Z into -X: our heading pi.
    s = math.sqrt(0.5)
    assert quaternion_to_heading([0, s, 0, s]) == pytest.approx(math.pi)
    # -90 deg about +Y: facing +X, our heading 0.
    assert quaternion_to_heading([0, -s, 0, s]) == pytest.approx(0.0, abs=1e-12)
    for theta in np.linspace(-3.1, 3.1, 13):
        assert quaternion_to_heading(heading_to_quaternion(theta)) == pytest.approx(theta, abs=1e-5)
    with pytest.raises(ValueError, match="unit quaternion"):
        quaternion_to_heading([0, 0, 0, 2])


def test_round_trip_and_habitat_layout(tmp_path: Path) -> None:
    eps = [make_episode("a_0000"), make_episode("a_0001", heading=-2.0)]
    path = tmp_path / "a.json.gz"
    save_episodes(path, eps)
    doc = json.loads(gzip.decompress(path.read_bytes()))
    assert set(doc) >= {"episodes", "goals_by_category", "category_to_task_category_id",
                        "category_to_scene_annotation_category_id"}
    assert doc["category_to_task_category_id"]["chair"] == 0
    assert doc["category_to_scene_annotation_category_id"]["tv"] == 6
    raw = doc["episodes"][0]
    assert raw["start_position"] == [3.0, 0.0, 1.5]
    assert set(raw["info"]) == {"geodesic_distance", "euclidean_distance", "closest_goal_object_id"}
    goal = doc["goals_by_category"]["a.glb_chair"][0]
    assert goal["position"] == [1.0, 0.45, -2.0]
    assert set(goal["view_points"][0]) == {"agent_state", "iou"}
    assert set(goal["view_points"][0]["agent_state"]) == {"position", "rotation"}
    back = load_episodes(path)
    # Everything survives; headings through 6-digit quaternions to about 1e-6 rad.
    assert [dict(e.__dict__, start_heading=0) for e in back] == [dict(e.__dict__, start_heading=0) for e in eps]
    assert back[0].goals == eps[0].goals
    assert back[0].start_heading == pytest.approx(0.3, abs=1e-6)
    assert back[1].start_heading == pytest.approx(-2.0, abs=1e-6)
    assert back[0].goals[0].view_points[0].heading == pytest.approx(math.pi, abs=1e-6)
    # Writing what was read gives the same bytes.
    again = tmp_path / "b.json.gz"
    save_episodes(again, back)
    assert again.read_bytes() == path.read_bytes()


def test_split_layout_reads_content_files(tmp_path: Path) -> None:
    eps = [make_episode("a_0000"), Episode(**{**make_episode("b_0000").__dict__, "scene_id": "val/b.glb"})]
    written = save_split(tmp_path / "val", "val", eps)
    assert [p.relative_to(tmp_path).as_posix() for p in written] == [
        "val/val.json.gz", "val/content/a.json.gz", "val/content/b.json.gz"]
    main = json.loads(gzip.decompress((tmp_path / "val" / "val.json.gz").read_bytes()))
    assert main["episodes"] == []
    assert [e.scene_id for e in load_episodes(tmp_path / "val" / "val.json.gz")] == ["val/a.glb", "val/b.glb"]


def _write(tmp_path: Path, mutate) -> Path:
    path = tmp_path / "bad.json"
    save_episodes(path, [make_episode()])
    doc = json.loads(path.read_text())
    mutate(doc)
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "mutate, pattern",
    [
        (lambda d: d["episodes"][0].update(object_category="sofa"), r"a_0000.*object_category.*unknown category 'sofa'"),
        (lambda d: d["episodes"][0].update(start_position=[1.0, 2.0]), r"a_0000.*'start_position'.*3 numbers"),
        (lambda d: d["episodes"][0].update(start_position=[1.0, "x", 2.0]), r"a_0000.*'start_position'"),
        (lambda d: d["episodes"][0].pop("start_rotation"), r"a_0000.*missing key 'start_rotation'"),
        (lambda d: d["episodes"][0].update(start_rotation=[0, 0, 0, 3]), r"a_0000.*'start_rotation'.*unit"),
        (lambda d: d["episodes"][0]["info"].pop("geodesic_distance"), r"a_0000.*info\.geodesic_distance"),
        (lambda d: d["episodes"][0]["info"].update(euclidean_distance=-1), r"a_0000.*info\.euclidean_distance"),
        (lambda d: d.pop("goals_by_category"), r"goals_by_category"),
        (lambda d: d.pop("category_to_task_category_id"), r"category_to_task_category_id"),
        (lambda d: d["goals_by_category"].clear(), r"a_0000.*a\.glb_chair"),
        (lambda d: d["goals_by_category"]["a.glb_chair"][0].pop("position"), r"a\.glb_chair.*'position'"),
        (lambda d: d["goals_by_category"]["a.glb_chair"][0]["view_points"][0].pop("agent_state"), r"view_points\[0\]"),
    ],
)
def test_malformed_files_name_file_episode_and_field(tmp_path: Path, mutate, pattern) -> None:
    path = _write(tmp_path, mutate)
    with pytest.raises(EpisodeFileError, match=r"bad\.json") as err:
        load_episodes(path)
    assert err.match(pattern)


def test_unreadable_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFileError, match="not found"):
        load_episodes(tmp_path / "none.json.gz")
    (tmp_path / "junk.json.gz").write_bytes(b"not gzip")
    with pytest.raises(EpisodeFileError, match=r"junk\.json\.gz.*not a readable"):
        load_episodes(tmp_path / "junk.json.gz")
