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
        (lambda d: d["episodes"][0].update(object_category="unicorn"), r"a_0000.*object_category.*'unicorn' missing from category_to_task"),
        (lambda d: d["episodes"][0].update(start_position=[1.0, 2.0]), r"a_0000.*'start_position'.*3 numbers"),
        (lambda d: d["episodes"][0].update(start_position=[1.0, "x", 2.0]), r"a_0000.*'start_position'"),
        (lambda d: d["episodes"][0].pop("start_rotation"), r"a_0000.*missing key 'start_rotation'"),
        (lambda d: d["episodes"][0].update(start_rotation=[0, 0, 0, 3]), r"a_0000.*'start_rotation'.*unit"),
        (lambda d: d["episodes"][0]["info"].update(geodesic_distance="far"), r"a_0000.*info\.geodesic_distance"),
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


# --- goal regions and sampling on a hand-built scene --------------------------------------

from objnav.sim.navgrid import NavGrid  # noqa: E402
from objnav.task.goals import GoalIndex  # noqa: E402
from objnav.task.sampling import category_quota, sample_episodes  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from scenes_helpers import make_room_scene  # noqa: E402

# The documented start rules (README "The dataset", objnav.task.sampling): geodesic start
# distance in [1.5, 30] m; a start with geodesic/Euclidean < 1.05 is kept with probability
# 0.5, else re-drawn; the 50th draw is kept whatever it is.
MIN_START_M, MAX_START_M = 1.5, 30.0
STRAIGHT_RATIO = 1.05
STRAIGHT_KEEP_PROB = 0.5
MAX_DRAWS = 50
STRAIGHT_SAMPLE_EPISODES = 2000  # a tenth of a second; 4 standard errors are then 0.041


@pytest.fixture(scope="module")
def house():
    # 6 x 4 room split by a wall at x in [2.9, 3.1] from y = 0 to 3 (gap of 1 m at the top);
    # a chair on each side, a tv on the wall at 1.2-1.8 m (above the agent: not an obstacle).
    scene = make_room_scene(
        6.0, 4.0,
        inner_walls=[((2.9, 0.0), (3.1, 3.0))],
        objects=[("chair", (0.3, 0.3, 0.0), (0.8, 0.8, 0.9)),
                 ("chair", (5.2, 0.3, 0.0), (5.7, 0.8, 0.9)),
                 ("tv", (5.95, 2.0, 1.2), (6.0, 3.0, 1.8))],
        name="two_rooms",
    )
    return scene, NavGrid.from_scene(scene)


def test_wall_tv_region_is_within_a_metre_of_the_panel(house) -> None:
    scene, grid = house
    reg = GoalIndex(scene, grid).region("tv")
    assert reg is not None and reg.region.any()
    xy = grid.cell_to_world(np.argwhere(reg.region))
    # Distance from each region cell centre to the panel's rectangle [5.95, 6] x [2, 3].
    dx = np.maximum(5.95 - xy[:, 0], 0.0)
    dy = np.maximum(np.maximum(2.0 - xy[:, 1], xy[:, 1] - 3.0), 0.0)
    assert np.hypot(dx, dy).max() <= 1.0 + grid.cell_m  # a cell of rasterisation slack
    assert reg.distance(5.5, 2.5) == 0.0 and reg.distance(1.0, 2.0) > 3.0
    assert GoalIndex(scene, grid).region("bed") is None  # not in the house


def test_sampled_episodes_obey_the_rules(house, tmp_path: Path) -> None:
    scene, grid = house
    eps = sample_episodes(scene, grid, 30, np.random.default_rng(0), scene_id="val/two_rooms.glb")
    assert len(eps) == 30
    counts = {c: sum(e.object_category == c for e in eps) for c in ("chair", "tv")}
    assert counts == {"chair": 15, "tv": 15}
    goals = GoalIndex(scene, grid)
    ratios = []
    for e in eps:
        assert 1.5 <= e.geodesic_distance <= 30.0 and math.isfinite(e.geodesic_distance)
        assert scene.objects_of(e.object_category)
        assert grid.is_navigable(np.asarray(e.start_position[:2]))
        reg = goals.region(e.object_category)
        assert reg.distance(*e.start_position[:2]) == pytest.approx(e.geodesic_distance)
        assert e.closest_goal_object_id in {g.object_id for g in e.goals}
        assert e.euclidean_distance <= e.geodesic_distance + 0.05
        ratios.append(e.geodesic_distance / e.euclidean_distance)
    assert any(r >= 1.05 for r in ratios)  # the dividing wall forces detours
    assert all(g.view_points for e in eps for g in e.goals)
    assert all(0.0 <= v.iou <= 1.0 for e in eps for g in e.goals for v in g.view_points)
    again = sample_episodes(scene, grid, 30, np.random.default_rng(0), scene_id="val/two_rooms.glb")
    assert again == eps
    # Round trip with the navigable check on.
    path = tmp_path / "two.json.gz"
    save_episodes(path, eps)
    back = load_episodes(path, navgrids={"val/two_rooms.glb": grid})
    assert [e.episode_id for e in back] == [e.episode_id for e in eps]


def _expected_straight_share(p: float, q: float, max_draws: int) -> float:
    """Share of straight episodes when each draw is straight with probability p.

    A draw is kept if it is not straight (1 - p) or, being straight, with probability q;
    a straight draw dropped (r = p (1 - q)) leads to the next draw, and draw ``max_draws``
    is kept as it comes: P = p q (1 + r + ... + r^(max_draws - 2)) + r^(max_draws - 1) p.
    Without the cap this is p q / (p q + 1 - p) (p / (2 - p) for q = 1/2).
    """
    r = p * (1.0 - q)
    return p * q * (1.0 - r ** (max_draws - 1)) / (1.0 - r) + r ** (max_draws - 1) * p


def _candidate_ratios(scene, grid, category: str) -> np.ndarray:
    """Geodesic / Euclidean start distance of every candidate start cell of ``category``,
    the Euclidean one by hand: cell centre to the nearest region cell centre."""
    reg = GoalIndex(scene, grid).region(category)
    geo = reg.field_m
    cand = grid.navigable & np.isfinite(geo) & (geo >= MIN_START_M) & (geo <= MAX_START_M)
    euc, _ = cKDTree(grid.cell_to_world(np.argwhere(reg.region))).query(grid.cell_to_world(np.argwhere(cand)))
    np.testing.assert_allclose(reg.euclidean_field()[cand], euc, atol=1e-5)
    return geo[cand] / euc


def test_straight_starts_are_kept_half_the_time(house) -> None:
    """The tv's starts mix straight and detour cells; only the rejection rule gives ~0.31."""
    scene, grid = house
    p = float(np.mean(_candidate_ratios(scene, grid, "tv") < STRAIGHT_RATIO))
    assert 0.3 < p < 0.7  # a real mix (0.473 here): rejection or none differ by 0.16
    expected = _expected_straight_share(p, STRAIGHT_KEEP_PROB, MAX_DRAWS)
    assert expected == pytest.approx(p / (2.0 - p), abs=1e-12)  # the cap (r^49 ~ 1e-31) is moot here
    eps = sample_episodes(scene, grid, STRAIGHT_SAMPLE_EPISODES, np.random.default_rng(0), categories=["tv"])
    share = float(np.mean([e.geodesic_distance / e.euclidean_distance < STRAIGHT_RATIO for e in eps]))
    bound = 4.0 * math.sqrt(expected * (1.0 - expected) / len(eps))
    assert abs(share - expected) < bound, (share, expected, p)


def test_a_house_of_only_straight_starts_still_yields_episodes(house) -> None:
    """Every chair start is straight (p = 1): each draw is re-drawn half the time, the 50th kept."""
    scene, grid = house
    assert np.all(_candidate_ratios(scene, grid, "chair") < STRAIGHT_RATIO)
    assert _expected_straight_share(1.0, STRAIGHT_KEEP_PROB, MAX_DRAWS) == pytest.approx(1.0)
    eps = sample_episodes(scene, grid, 20, np.random.default_rng(0), categories=["chair"])
    assert len(eps) == 20 and all(e.geodesic_distance / e.euclidean_distance < STRAIGHT_RATIO for e in eps)


def test_start_off_navigable_area_is_an_error(house, tmp_path: Path) -> None:
    scene, grid = house
    eps = sample_episodes(scene, grid, 2, np.random.default_rng(1), scene_id="val/two_rooms.glb")
    bad = [Episode(**{**eps[0].__dict__, "start_position": (3.0, 1.0, 0.0)})]  # inside the wall
    path = tmp_path / "off.json.gz"
    save_episodes(path, bad)
    with pytest.raises(EpisodeFileError, match=rf"off\.json\.gz.*{bad[0].episode_id}.*start_position.*off the navigable"):
        load_episodes(path, navgrids={"val/two_rooms.glb": grid})


def test_category_quota_is_balanced() -> None:
    q = category_quota(["chair", "bed", "tv"], 10, np.random.default_rng(0))
    counts = sorted(q.count(c) for c in ("chair", "bed", "tv"))
    assert counts == [3, 3, 4] and len(q) == 10
