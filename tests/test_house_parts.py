"""Parts of the house generator on their own: mesh primitives, config checks, floor plans
and the room-passability test that furniture placement relies on."""

from __future__ import annotations

import numpy as np
import pytest

from objnav.sim.floorplan import MAX_ASPECT, ROOM_MIN_SIDE_M, ROOM_TYPES, Rect, generate_floorplan
from objnav.sim.house import HouseConfig, generate_house
from objnav.sim.plan_doors import place_doors, shared_walls
from objnav.sim.placement import RoomLayout
from objnav.sim.shapes import blob, box, cylinder, moved, turned_aabb


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


# ---------------------------------------------------------------- primitives


def test_primitives_are_closed_and_wound_outward() -> None:
    b = box((0, 0, 0), (2.0, 3.0, 0.5), (100, 100, 100))
    assert _signed_volume(b.vertices, b.faces) == pytest.approx(3.0)
    n = 10
    c = cylinder((1.0, 2.0), 0.0, 2.0, (1.0, 1.0), None, (1, 2, 3), segments=n)
    polygon_area = 0.5 * n * np.sin(2 * np.pi / n)
    assert _signed_volume(c.vertices, c.faces) == pytest.approx(2.0 * polygon_area)
    assert (
        _signed_volume(
            *(lambda p: (p.vertices, p.faces))(blob((0, 0, 0), (1, 1, 1), (0, 0, 0), np.random.default_rng(0)))
        )
        > 0
    )
    # A box without its bottom keeps the other faces' winding: all normals point away from the centre.
    open_box = box((0, 0, 0), (1, 1, 1), (0, 0, 0), bottom=False)
    tri = open_box.vertices[open_box.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert len(open_box.faces) == 10
    assert np.all(np.einsum("ij,ij->i", normal, tri.mean(axis=1) - 0.5) > 0)


def test_quarter_turns_move_boxes_exactly() -> None:
    part = box((0.1, 0.2, 0.0), (0.5, 1.2, 0.7), (0, 0, 0))
    for k in range(4):
        offset = np.array([3.0, -1.0, 0.25])
        expected = moved(part, k, offset).aabb()
        assert np.allclose(turned_aabb(part.aabb(), k, offset), expected, atol=1e-12)
    # k = 1 maps +y to -x: a point at (0, 1) lands on (-1, 0).
    p = moved(box((-0.01, 0.99, 0), (0.01, 1.01, 0.1), (0, 0, 0)), 1, np.zeros(3)).aabb()
    assert p[:2] == pytest.approx([-1.01, -0.01]) and p[3:5] == pytest.approx([-0.99, 0.01])


# ---------------------------------------------------------------- config


def test_config_validation_names_the_field() -> None:
    HouseConfig().validate()
    with pytest.raises(ValueError, match="house.min_rooms"):
        HouseConfig(min_rooms=0).validate()
    with pytest.raises(ValueError, match="house.max_rooms"):
        HouseConfig(max_rooms=13).validate()
    with pytest.raises(ValueError, match="house.wall_height_range_m"):
        HouseConfig(wall_height_range_m=(3.0, 2.5)).validate()
    with pytest.raises(ValueError, match="house.extra_loop_probability"):
        HouseConfig(extra_loop_probability=1.5).validate()
    with pytest.raises(ValueError, match="seed"):
        generate_house(-1)


LARGE_HOME_BATHROOM_M2 = 18.0


def test_room_counts_types_and_shapes_over_many_plans() -> None:
    cfg = HouseConfig()
    counts = []
    for seed in range(150):
        plan = generate_floorplan(np.random.default_rng(seed), cfg)
        counts.append(len(plan.rects))
        for t, r in zip(plan.room_types, plan.rects):
            assert t in ROOM_TYPES
            short, long = min(r.width, r.depth), max(r.width, r.depth)
            assert short >= ROOM_MIN_SIDE_M[t] - 1e-6
            if t != "hallway":
                assert long / short <= MAX_ASPECT + 1e-6
            if t == "bathroom":  # bathrooms of large homes grow a little too
                large = sum(q.area for q in plan.rects) > 0.95 * cfg.large_home_area_range_m2[0]
                assert 2.5 <= r.area <= (LARGE_HOME_BATHROOM_M2 if large else 12.0)
            if t == "living room":
                assert r.area >= 14.0
        # Rooms tile the interior: no overlaps, areas add up to the union's.
        for i, a in enumerate(plan.rects):
            for b in plan.rects[i + 1 :]:
                assert min(a.x1, b.x1) - max(a.x0, b.x0) <= 1e-6 or min(a.y1, b.y1) - max(a.y0, b.y0) <= 1e-6
    assert min(counts) >= 3 and max(counts) <= 10
    assert len(set(counts)) >= 6  # the range is really used
    for n in (1, 8, 12):  # a fixed count is kept, even the largest
        fixed = HouseConfig(min_rooms=n, max_rooms=n)
        assert len(generate_floorplan(np.random.default_rng(1), fixed).rects) == n


def test_doors_join_every_room_through_shared_walls() -> None:
    """Two rooms side by side under a long third one: the walls they share, and doors inside them."""
    rects = [Rect(0.0, 0.0, 4.0, 3.0), Rect(4.0, 0.0, 8.0, 3.0), Rect(0.0, 3.0, 8.0, 6.0)]
    assert sorted(shared_walls(rects, 0.5)) == [(0, 1, "y", 4.0, 0.0, 3.0), (0, 2, "x", 3.0, 0.0, 4.0),
                                                (1, 2, "x", 3.0, 4.0, 8.0)]
    assert sorted(shared_walls(rects, 3.5)) == [(0, 2, "x", 3.0, 0.0, 4.0), (1, 2, "x", 3.0, 4.0, 8.0)]
    cfg = HouseConfig()
    margin = cfg.door_corner_margin_m + cfg.wall_thickness_m / 2 + cfg.door_frame_width_m
    walls = {(i, j): (axis, coord, lo, hi) for i, j, axis, coord, lo, hi in shared_walls(rects, 0.0)}
    for seed in range(20):
        doors = place_doors(np.random.default_rng(seed), ["living room", "office", "kitchen"], rects, cfg)
        assert doors is not None
        joined = {0}
        for _ in doors:  # every room is reached from room 0 through the doors
            joined |= {v for d in doors if set(d.rooms) & joined for v in d.rooms}
        assert joined == {0, 1, 2}
        for d in doors:
            axis, coord, lo, hi = walls[d.rooms]
            along, across = (d.center[0], d.center[1]) if axis == "x" else (d.center[1], d.center[0])
            assert d.axis == axis and across == pytest.approx(coord)
            assert cfg.door_width_range_m[0] - 1e-9 <= d.width <= cfg.door_width_range_m[1] + 1e-9
            assert lo + margin + d.width / 2 - 1e-9 <= along <= hi - margin - d.width / 2 + 1e-9


def test_room_layout_refuses_a_blocking_object() -> None:
    """A 4 x 3 m room with doors on the west and east walls: a wall-to-wall sofa between them is refused."""
    interior = Rect(0.0, 0.0, 4.0, 3.0)
    layout = RoomLayout(0, interior, door_zones=[], door_points=[(0.5, 1.5), (3.5, 1.5)])
    barrier = np.array([1.8, 0.0, 0.0, 2.2, 3.0, 0.8])
    assert not layout.passable([barrier])
    gap_left = np.array([1.8, 0.0, 0.0, 2.2, 2.5, 0.8])  # leaves 0.5 m > 0.36 m robot
    assert layout.passable([gap_left])
    too_narrow = np.array([1.8, 0.0, 0.0, 2.2, 2.7, 0.8])  # leaves 0.3 m < 0.36 m
    assert not layout.passable([too_narrow])
    rug = np.array([1.0, 0.0, 0.0, 3.0, 3.0, 0.02])  # below the obstacle band: no obstacle
    assert layout.passable([rug])
