"""The navigable grid from meshes and its geodesics, against hand-computed numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenes_helpers import box, make_room_scene, quad

from scipy import ndimage

from objnav.sim.navgrid import NavGrid, navigable_from_masks
from objnav.sim.scene import SceneBuilder

R = 0.18  # agent radius (SimConfig default)
CELL = 0.05


def test_box_room_area_and_extent_match_hand_computation() -> None:
    grid = NavGrid.from_scene(make_room_scene(4.0, 6.0))
    # interior [0, 4] x [0, 6] shrunk by the radius on every side
    expected = (4.0 - 2 * R) * (6.0 - 2 * R)
    one_cell_row = CELL * 2 * ((4.0 - 2 * R) + (6.0 - 2 * R))
    assert abs(grid.area_m2 - expected) <= one_cell_row
    rows, cols = np.nonzero(grid.navigable)
    lo = grid.cell_to_world(np.array([rows.min(), cols.min()]))
    hi = grid.cell_to_world(np.array([rows.max(), cols.max()]))
    # outermost navigable centres lie at the eroded boundary, to +-half a cell (the
    # clearance is measured between cell centres) plus one cell of quantisation
    assert R - CELL / 2 <= lo[0] <= R + CELL and R - CELL / 2 <= lo[1] <= R + CELL
    assert 4.0 - R - CELL <= hi[0] <= 4.0 - R + CELL / 2 and 6.0 - R - CELL <= hi[1] <= 6.0 - R + CELL / 2
    # floor under the walls too; the walls themselves are obstacles
    assert grid.obstacle[tuple(grid.world_to_cell(np.array([-0.05, 3.0])))]
    assert not grid.obstacle[tuple(grid.world_to_cell(np.array([2.0, 3.0])))]


def test_obstacle_band_and_floor_height() -> None:
    objects = [
        ("dining table", (1.0, 1.0, 0.70), (2.0, 2.0, 0.75)),  # top in the band: whole footprint blocked
        ("rug", (1.0, 3.5, 0.0), (2.5, 5.0, 0.02)),  # below floor + 0.1: walkable
        ("shelf", (2.8, 3.5, 1.0), (3.6, 4.5, 1.5)),  # above the agent: walkable under it
        ("chair", (3.0, 1.5, 0.0), (3.03, 1.53, 0.45)),  # a 3 cm leg: a disc of radius ~R blocked
    ]
    scene = make_room_scene(4.0, 6.0, objects=objects)
    grid = NavGrid.from_scene(scene)
    at = lambda x, y: bool(grid.is_navigable(np.array([x, y])))  # noqa: E731
    m = 1.6 * CELL  # the eroded edge is exact to half a cell, a query point's cell to one
    assert not at(1.5, 1.5) and not at(1.5, 2.0 + R - m)
    assert at(1.5, 2.0 + R + m)
    assert at(1.75, 4.25) and at(3.2, 4.0)
    assert not at(3.015, 1.53 + R - m) and at(3.015, 1.53 + R + m)

    # the same room one metre up with floor_height 1: the same grid, shifted
    raised = NavGrid.from_scene(_shift_up(scene, 1.0))
    assert raised.floor_height == 1.0
    assert raised.area_m2 == pytest.approx(grid.area_m2)


# Thin boxes 1-2 cm either side of the band's edges (floor + 0.1 m, floor + 0.88 m; geometry
# touching [lo, hi] blocks, raster.band_cells): (z range, blocks). Footprints 0.4 m square.
THIN_BOXES = [
    ((0.08, 0.09), False),  # below the floor clearance: stepped over
    ((0.89, 0.95), False),  # above the agent's height: walked under
    ((0.11, 0.13), True),
    ((0.85, 0.87), True),
]
THIN_BOX_CORNERS = [(0.8, 1.0), (2.8, 1.0), (0.8, 3.5), (2.8, 3.5)]  # (x, y) of each lower-left corner
THIN_BOX_SIDE = 0.4


@pytest.mark.parametrize("floor_height", [0.0, 1.0])
def test_thin_boxes_at_the_band_edges_block_or_not(floor_height: float) -> None:
    """The band is measured from the floor: 1-2 cm outside it is free, 1-2 cm inside blocks."""
    objects = [("rug", (x, y, z0), (x + THIN_BOX_SIDE, y + THIN_BOX_SIDE, z1))
               for ((z0, z1), _), (x, y) in zip(THIN_BOXES, THIN_BOX_CORNERS)]
    scene = make_room_scene(4.0, 6.0, objects=objects)
    grid = NavGrid.from_scene(_shift_up(scene, floor_height) if floor_height else scene)
    assert grid.floor_height == floor_height
    at = lambda x, y: bool(grid.is_navigable(np.array([x, y])))  # noqa: E731
    m = 1.6 * CELL  # as in test_obstacle_band_and_floor_height
    for (_, blocks), (x, y) in zip(THIN_BOXES, THIN_BOX_CORNERS):
        cx, top = x + THIN_BOX_SIDE / 2, y + THIN_BOX_SIDE
        centre = tuple(grid.world_to_cell(np.array([cx, y + THIN_BOX_SIDE / 2])))
        assert bool(grid.obstacle[centre]) == blocks, (x, y)
        assert at(cx, y + THIN_BOX_SIDE / 2) != blocks, (x, y)
        # within the agent radius of the box's far edge: blocked only by a blocking box
        assert at(cx, top + R - m) != blocks, (x, y)
        assert at(cx, top + R + m), (x, y)


def _shift_up(scene, dz: float):
    from dataclasses import replace

    v = scene.vertices.copy()
    v[:, 2] += dz
    return replace(scene, vertices=v, floor_height=scene.floor_height + dz)


def test_wall_with_gap_joins_and_a_narrow_gap_splits() -> None:
    def room_with_gap(gap: float) -> NavGrid:
        # wall along x at y in [2, 2.1] with a gap [1.5, 1.5 + gap]: 2 m below, 3.9 m above
        walls = [((0.0, 2.0), (1.5, 2.1)), ((1.5 + gap, 2.0), (4.0, 2.1))]
        return NavGrid.from_scene(make_room_scene(4.0, 6.0, inner_walls=walls), keep="all")

    wide = room_with_gap(0.8)
    assert wide.components().max() == 1
    a, b = np.array([1.01, 1.01]), np.array([1.01, 5.01])
    # through the gap, around the eroded end of the left wall piece (the right one is clear)
    a_c, b_c = wide.snap(a), wide.snap(b)
    hand = _path_around_wall_end(a_c, b_c, np.array([1.5, 2.0]), np.array([1.5, 2.1]), R)
    assert abs(wide.geodesic_distance(a, b) - hand) <= 0.05 + 0.02 * hand

    narrow = room_with_gap(0.3)  # narrower than the agent (2R = 0.36): two components
    assert narrow.components().max() == 2
    assert narrow.geodesic_distance(a, b) == math.inf
    largest = NavGrid.from_scene(make_room_scene(4.0, 6.0, inner_walls=[((0.0, 2.0), (1.5, 2.1)), ((1.8, 2.0), (4.0, 2.1))]))
    assert largest.components().max() == 1
    assert largest.is_navigable(b) and not largest.is_navigable(a)  # the 3.9 m part is larger


def _path_around_wall_end(a: np.ndarray, b: np.ndarray, corner_lo: np.ndarray, corner_hi: np.ndarray, r: float) -> float:
    """Taut string from a (below) to b (above) around the eroded end of a wall along -x.

    The wall's end face runs from corner_lo to corner_hi (same x); a is below-left, b
    above-left. Path: tangent to the circle of radius r about corner_lo, arc to the end
    face's offset line x = corner.x + r, straight up by the wall's thickness, arc, tangent.
    """

    def tangent_and_arc(p: np.ndarray, c: np.ndarray, sign: float) -> float:
        d = p - c
        dist = float(np.hypot(*d))
        phi_p = math.atan2(sign * d[1], d[0])  # mirror the upper case onto the lower one
        phi_t = phi_p + math.acos(r / dist)
        return math.sqrt(dist**2 - r**2) + r * (0.0 - phi_t)

    return tangent_and_arc(a, corner_lo, 1.0) + (corner_hi[1] - corner_lo[1]) + tangent_and_arc(b, corner_hi, -1.0)


def test_geodesic_around_a_wall_end_matches_hand_computation() -> None:
    # room 8 x 6; a 0.1 m wall from the left side to x = 5 at y in [2.95, 3.05]
    grid = NavGrid.from_scene(make_room_scene(8.0, 6.0, inner_walls=[((0.0, 2.95), (5.0, 3.05))]))
    for a, b in [((4.01, 2.01), (4.01, 4.01)), ((2.01, 1.01), (3.51, 5.01))]:
        a_c, b_c = grid.snap(np.array(a)), grid.snap(np.array(b))  # compare cell centres
        hand = _path_around_wall_end(a_c, b_c, np.array([5.0, 2.95]), np.array([5.0, 3.05]), R)
        got = grid.geodesic_distance(a_c, b_c)
        assert abs(got - hand) <= 0.05 + 0.02 * hand, (a, b, got, hand)
    # in the open the geodesic is the straight line
    p, q = grid.snap(np.array([6.0, 0.5])), grid.snap(np.array([7.5, 5.5]))
    assert grid.geodesic_distance(p, q) == pytest.approx(np.hypot(*(q - p)), abs=0.02, rel=0.01)


def test_target_behind_a_closed_wall_is_unreachable() -> None:
    grid = NavGrid.from_scene(make_room_scene(4.0, 6.0, inner_walls=[((0.0, 2.0), (4.0, 2.1))]), keep="all")
    target = np.zeros(grid.shape, dtype=bool)
    target[tuple(grid.world_to_cell(np.array([2.0, 1.0])))] = True
    field = grid.geodesic_field(target)
    assert np.isinf(field[tuple(grid.world_to_cell(np.array([2.0, 4.0])))])
    assert np.isfinite(field[tuple(grid.world_to_cell(np.array([3.0, 1.5])))])
    assert np.all(np.isinf(field[~grid.navigable]))
    assert np.all(np.isfinite(field) == (grid.components() == grid.components()[target]))
    assert grid.geodesic_distance(np.array([2.0, 1.0]), np.array([2.0, 4.0])) == math.inf


def test_field_to_a_region_and_point_distances_in_open_space() -> None:
    nav = np.ones((120, 160), dtype=bool)
    grid = NavGrid.from_arrays(nav, origin=(-1.0, 2.0), cell_m=CELL)
    centres = grid.cell_to_world(np.argwhere(nav)).reshape(120, 160, 2)
    c0 = np.array([2.0, 5.0])
    dist_c = np.linalg.norm(centres - c0, axis=-1)
    region = dist_c <= 0.5
    field = grid.geodesic_field(region)
    assert np.all(field[region] == 0.0)
    # distance to the region: from each centre to the nearest region cell centre
    outside = ~region
    expected = ndimage.distance_transform_edt(~region)[outside] * CELL
    err = field[outside] - expected
    assert np.all(np.abs(err) <= 0.03 + 0.01 * expected)
    # a single cell: an edge neighbour is one cell away, the far corner the straight line
    single = np.zeros_like(nav)
    single[60, 80] = True
    f = grid.geodesic_field(single)
    assert f[60, 81] == pytest.approx(CELL) and f[61, 80] == pytest.approx(CELL)
    assert f[0, 0] == pytest.approx(CELL * math.hypot(60, 80), rel=0.005)


def test_world_cell_round_trip_snap_and_sampling() -> None:
    rng = np.random.default_rng(3)
    grid = NavGrid.from_scene(make_room_scene(4.0, 6.0, inner_walls=[((1.0, 2.0), (3.0, 2.1))]))
    xy = rng.uniform([-0.5, -0.5], [4.5, 6.5], size=(500, 2))
    rc = grid.world_to_cell(xy)
    centres = grid.cell_to_world(rc)
    assert np.all(np.abs(centres - xy) <= CELL / 2 + 1e-12)
    assert np.array_equal(grid.world_to_cell(centres), rc)
    assert not grid.is_navigable(np.array([[-100.0, 0.0], [2.0, 2.05]])).any()

    snapped = grid.snap(np.array([2.0, 2.05]))  # inside the wall: the eroded edge is R + 0.05 m away
    assert grid.is_navigable(snapped)
    assert np.hypot(*(snapped - [2.0, 2.05])) == pytest.approx(0.05 + R, abs=1.5 * CELL)
    inside = np.array([1.0, 1.0])
    assert np.allclose(grid.snap(inside), grid.cell_to_world(grid.world_to_cell(inside)))

    pts = grid.sample_navigable(np.random.default_rng(0), 200)
    assert pts.shape == (200, 2) and grid.is_navigable(pts).all()
    assert np.array_equal(pts, grid.sample_navigable(np.random.default_rng(0), 200))


def test_erosion_of_arrays_and_input_checks() -> None:
    floor = np.zeros((40, 40), dtype=bool)
    floor[5:35, 5:35] = True  # 30 cells = 1.5 m square of floor
    obstacle = np.zeros_like(floor)
    nav = navigable_from_masks(floor, obstacle, R, CELL)
    # floor edge at 0.25 m from the grid's corner; centres farther than R from it remain
    side = int(np.sum(nav[20]))
    assert abs(side * CELL - (1.5 - 2 * R)) <= CELL
    with pytest.raises(ValueError, match="keep"):
        navigable_from_masks(floor, obstacle, R, CELL, keep="biggest")
    with pytest.raises(ValueError, match="obstacle"):
        NavGrid.from_arrays(nav, obstacle=np.zeros((3, 3), bool))
    b = SceneBuilder("no floor")
    box(b, (0, 0, 1.0), (1, 1, 2.0), (1, 2, 3), b.new_instance("shelf"))
    with pytest.raises(ValueError, match="no floor.*no horizontal triangle"):
        NavGrid.from_scene(b.build())
    quad(b, (0, 0), (2, 2), 0.0, (5, 5, 5), b.new_instance("floor"))
    assert NavGrid.from_scene(b.build()).area_m2 > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_generated_house_doors_join_every_room(seed: int) -> None:
    from objnav.sim.house import generate_house

    scene = generate_house(seed)
    grid = NavGrid.from_scene(scene)
    floor_area = grid.floor.sum() * CELL**2
    assert 0.3 * floor_area < grid.area_m2 < floor_area
    # doors are wider than the agent and kept clear, so each is on the one kept component
    assert grid.is_navigable(np.array([d.center for d in scene.doors])).all()
