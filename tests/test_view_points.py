"""Users' Habitat episodes: the 0.1 m view-point success discs and the 0.1 m start snap, by hand.

One empty 6 x 4 m room (interior [0, 6] x [0, 4]) on the 5 cm grid, whose cell edges lie on
multiples of 5 cm: a point such as (2.0, 2.0) is a cell corner, so the cell centres around
it sit at odd multiples of 2.5 cm and their distances can be counted on paper.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from objnav.sim.gltf_io import save_scene
from objnav.sim.scene_source import SceneSettings
from objnav.task.config import VIEW_POINTS
from objnav.task.episodes import Episode, EpisodeFileError, GoalObject, ViewPoint
from objnav.task.habitat_episodes import check_episodes, scene_houses, view_point_region
from objnav.train.config import load_config
from scenes_helpers import make_room_scene

SCENE_ID = "room.glb"
CELL_M = 0.05
HALF = CELL_M / 2
# Habitat's success_distance (habitat-lab objectnav.yaml) and the README's start snap.
SUCCESS_M = 0.1
SNAP_M = 0.1
CORNER = (2.0, 2.0)
# Cell centres around a cell corner, at (i, j) half cells with i, j odd: sqrt(i^2 + j^2) * 2.5 cm.
RING_1_M = HALF * math.sqrt(2)  # (1, 1): 4 cells, 0.035 m
RING_2_M = HALF * math.sqrt(10)  # (1, 3), (3, 1): 8 cells, 0.079 m
RING_3_M = HALF * math.sqrt(18)  # (3, 3): 4 cells, 0.106 m, outside the disc
# Fast marching in the open is within 1.6 cm of the straight line (objnav.sim.navgrid).
FMM_SLACK_M = 0.02


@pytest.fixture(scope="module")
def house(tmp_path_factory: pytest.TempPathFactory):
    """The room as a user's scene file, loaded the way evaluation loads users' scenes."""
    scenes = tmp_path_factory.mktemp("scenes")
    save_scene(make_room_scene(6.0, 4.0, objects=[("chair", (4.5, 1.5, 0.0), (5.0, 2.0, 0.9))], name="vp_room"),
               scenes / SCENE_ID)
    cfg = load_config("cpu")
    houses = scene_houses(scenes, SceneSettings(), cfg.sim, cfg.embodiment)
    return houses, houses.get(SCENE_ID)


def _chair(house, views: list[tuple[float, float]]) -> GoalObject:
    chair = house.scene.objects_of("chair")[0]
    return GoalObject(chair.instance_id, "chair_0", "chair", (4.75, 1.75, 0.45),
                      tuple(ViewPoint((x, y, 0.0), 0.0, 0.5) for x, y in views))


def _centres(grid) -> np.ndarray:
    """(H, W, 2) world x, y of every cell centre, from the grid's origin by hand."""
    rows, cols = np.indices(grid.shape)
    return np.stack([grid.origin[0] + (cols + 0.5) * grid.cell_m, grid.origin[1] + (rows + 0.5) * grid.cell_m], -1)


def test_grid_puts_the_view_point_on_a_cell_corner(house) -> None:
    """The hand counts below assume 5 cm cells with edges on multiples of 5 cm."""
    _, h = house
    grid = h.navgrid
    assert grid.cell_m == CELL_M
    for o in grid.origin:
        assert o / CELL_M == pytest.approx(round(o / CELL_M), abs=1e-9)
    assert grid.is_navigable(np.array(CORNER))


def test_view_point_region_is_the_cells_within_a_tenth_of_a_metre(house) -> None:
    """12 cell centres lie within 0.1 m of a corner (4 at 0.035 m, 8 at 0.079 m); 0.106 m is out."""
    _, h = house
    grid = h.navgrid
    reg = view_point_region(h.scene, grid, [_chair(h, [CORNER])])
    assert reg is not None
    d = np.hypot(*np.moveaxis(_centres(grid) - np.array(CORNER), -1, 0))
    assert [int(np.isclose(d, r).sum()) for r in (RING_1_M, RING_2_M, RING_3_M)] == [4, 8, 4]
    hand = np.isclose(d, RING_1_M) | np.isclose(d, RING_2_M)
    assert hand.sum() == 12 and grid.navigable[hand].all()
    np.testing.assert_array_equal(reg.region, hand)
    assert (reg.field_m[hand] == 0).all() and (reg.field_m[grid.navigable & ~hand] > 0).all()
    assert reg.distance(*CORNER) == 0.0


def test_view_point_region_distance_a_metre_away(house) -> None:
    """From cell centre (3.025, 2.025) the nearest disc cell is (2.075, 2.025): 0.95 m (a 1 m disc: 0.05 m)."""
    _, h = house
    grid = h.navgrid
    reg = view_point_region(h.scene, grid, [_chair(h, [CORNER])])
    far = (3.01, 2.01)  # inside its cell: a point on a cell edge may fall either side in floating point
    hand = (3.0 + HALF) - (CORNER[0] + 3 * HALF)  # along the row y = 2.025: 0.95 m
    assert hand == pytest.approx(0.95)
    assert reg.distance(*far) == pytest.approx(hand, abs=FMM_SLACK_M)
    row, col = grid.world_to_cell(np.array(far))
    assert float(reg.euclidean_field()[row, col]) == pytest.approx(hand, abs=1e-6)


def test_view_point_whose_disc_misses_the_navigable_area_gives_no_region(house) -> None:
    """A view point 0.05 m from the wall: every cell centre within 0.1 m of it is too close to the wall."""
    _, h = house
    grid = h.navgrid
    near_wall = (0.05, 2.0)
    d = np.hypot(*np.moveaxis(_centres(grid) - np.array(near_wall), -1, 0))
    assert d[grid.navigable].min() > SUCCESS_M  # by hand: the first navigable centre is farther
    assert view_point_region(h.scene, grid, [_chair(h, [near_wall])]) is None


def _episode(eid: str, xy: tuple[float, float], goal: GoalObject) -> Episode:
    return Episode(eid, SCENE_ID, (xy[0], xy[1], 0.0), 0.0, "chair", math.nan, math.nan, None, (goal,))


def test_start_within_a_tenth_of_a_metre_snaps_and_farther_is_an_error(house) -> None:
    """Left of the room's navigable edge: 0.08 m from its first cell centre moves there, 0.13 and 0.15 m fail."""
    houses, h = house
    grid = h.navgrid
    goal = _chair(h, [CORNER])
    y = CORNER[1] + HALF  # a row of cell centres
    row = int(grid.world_to_cell(np.array([1.0, y]))[0])
    first = [int(np.flatnonzero(grid.navigable[r])[0]) for r in (row - 1, row, row + 1)]
    assert first[0] == first[1] == first[2]  # a straight edge: the nearest navigable cell is unique
    x0 = float(_centres(grid)[row, first[1], 0])
    # Inside: a start on the navigable area stays where it is (no snap to the centre).
    inside = (1.01, 1.02)
    # Off by 0.08 m (0.055 m past the area's edge): onto (x0, y).
    near = (x0 - 0.08, y)
    assert not grid.is_navigable(np.array(near))
    [kept, snapped] = check_episodes([_episode("inside", inside, goal), _episode("near", near, goal)],
                                     "eps.json", houses, VIEW_POINTS)
    assert kept.start_position == (inside[0], inside[1], 0.0)
    assert snapped.start_position == pytest.approx((x0, y, 0.0), abs=1e-9)
    # Info filled in from the snapped cell to the disc's cell (1.925, 2.025) on the same row.
    hand = (CORNER[0] - 3 * HALF) - x0
    assert snapped.euclidean_distance == pytest.approx(hand, abs=1e-6)
    assert snapped.geodesic_distance == pytest.approx(hand, abs=FMM_SLACK_M)
    assert snapped.closest_goal_object_id == goal.object_id
    # Off by 0.13 m (0.105 m past the edge too) and 0.15 m: the documented error.
    for off in (0.13, 0.15):
        far = (x0 - off, y)
        assert np.hypot(far[0] - x0, 0.0) > SNAP_M
        with pytest.raises(EpisodeFileError, match=rf"eps\.json: episode 'far'.*'start_position'.*off the "
                                                      rf"navigable area of 'room\.glb' \(more than {SNAP_M} m"):
            check_episodes([_episode("far", far, goal)], "eps.json", houses, VIEW_POINTS)
