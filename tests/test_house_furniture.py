"""The procedural house generator's furniture: objects that fit their rooms, clear doorways,
semantic ids and parts, TVs on a stand or a wall, room-type priors, low-poly meshes; and a
free floor that a 0.36 m robot can cross (checked on our own raster, independently of the
generator's bookkeeping).

The houses' structure (determinism, rooms, walls, doors) is tested in test_house.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from house_helpers import FRAME, SEEDS, T, _rect, houses  # noqa: F401 (fixture)
from objnav.sim.categories import CATEGORIES, DISTRACTOR_CATEGORIES, GOAL_CATEGORIES, STRUCTURE_CATEGORIES, category_id
from objnav.sim.house import HouseConfig
from objnav.sim.navgrid import NavGrid
from objnav.sim.scene import Scene

TOUCH_TOL = 1e-4
OBSTACLE_BAND = (0.1, 0.88)
AGENT_RADIUS = 0.18
CELL = 0.05


# ---------------------------------------------------------------- objects


def test_objects_inside_rooms_and_not_overlapping(houses: dict[int, Scene]) -> None:
    for s in houses.values():
        lo, hi = s.bounds
        boxes = np.array([[*o.bounds_min, *o.bounds_max] for o in s.objects])
        rects = {r.room_id: _rect(r) for r in s.rooms}
        for o, b in zip(s.objects, boxes):
            assert np.all(b[:3] >= lo - 1e-6) and np.all(b[3:] <= hi + 1e-6)
            x0, y0, x1, y1 = rects[o.room_id]
            # Inside the room's wall faces (walls are T thick, centred on the outline).
            assert b[0] >= x0 + T / 2 - 1e-4 and b[3] <= x1 - T / 2 + 1e-4, (s.name, o)
            assert b[1] >= y0 + T / 2 - 1e-4 and b[4] <= y1 - T / 2 + 1e-4, (s.name, o)
            assert b[2] >= -1e-6 and b[5] <= s.metadata["wall_height"]
        inter = np.minimum(boxes[:, None, 3:], boxes[None, :, 3:]) - np.maximum(boxes[:, None, :3], boxes[None, :, :3])
        overlap = np.all(inter > TOUCH_TOL, axis=2)
        np.fill_diagonal(overlap, False)
        assert (
            not overlap.any()
        ), f"{s.name}: {[(s.objects[i].category, s.objects[j].category) for i, j in zip(*np.nonzero(overlap))][:4]}"


def test_doorways_are_free_of_objects(houses: dict[int, Scene]) -> None:
    clearance = HouseConfig().door_clearance_m - 0.05
    for s in houses.values():
        for d in s.doors:
            half = d.width / 2 + FRAME
            if d.axis == "x":
                zone = (d.center[0] - half, d.center[1] - clearance, d.center[0] + half, d.center[1] + clearance)
            else:
                zone = (d.center[0] - clearance, d.center[1] - half, d.center[0] + clearance, d.center[1] + half)
            for o in s.objects:
                sep = (
                    o.bounds_max[0] <= zone[0]
                    or o.bounds_min[0] >= zone[2]
                    or o.bounds_max[1] <= zone[1]
                    or o.bounds_min[1] >= zone[3]
                )
                assert sep, f"{s.name}: {o.category} in front of door {d.center}"


def test_semantic_ids_and_parts(houses: dict[int, Scene]) -> None:
    for s in houses.values():
        assert set(np.unique(s.face_semantic).tolist()) <= set(range(1, len(CATEGORIES)))
        for o in s.objects:
            assert o.category in GOAL_CATEGORIES + DISTRACTOR_CATEGORIES
            faces = s.instance_faces(o.instance_id)
            assert len(faces) >= 10
            assert np.all(s.face_semantic[faces] == category_id(o.category))
        for cat in STRUCTURE_CATEGORIES:
            assert (s.face_semantic == category_id(cat)).any()
        # Composed objects: a chair is several parts (seat, back, legs or arms), not one box.
        for chair in s.objects_of("chair"):
            assert len(s.instance_faces(chair.instance_id)) >= 4 * 12


def test_tv_on_a_stand_or_on_the_wall(houses: dict[int, Scene]) -> None:
    n_tv = 0
    for s in houses.values():
        rects = {r.room_id: _rect(r) for r in s.rooms}
        for tv in s.objects_of("tv"):
            n_tv += 1
            b = np.array([*tv.bounds_min, *tv.bounds_max])
            cx, cy = (b[0] + b[3]) / 2, (b[1] + b[4]) / 2
            supports = [
                o
                for o in s.objects
                if o is not tv
                and abs(o.bounds_max[2] - b[2]) < 1e-3
                and o.bounds_min[0] <= cx <= o.bounds_max[0]
                and o.bounds_min[1] <= cy <= o.bounds_max[1]
            ]
            if supports:
                assert supports[0].category in ("cabinet", "dining table", "desk", "shelf", "counter")
                continue
            assert 1.0 <= (b[2] + b[5]) / 2 <= 1.8, f"{s.name}: wall tv centre at {(b[2] + b[5]) / 2}"
            x0, y0, x1, y1 = rects[tv.room_id]
            gaps = [b[0] - (x0 + T / 2), (x1 - T / 2) - b[3], b[1] - (y0 + T / 2), (y1 - T / 2) - b[4]]
            assert min(gaps) < 0.03, f"{s.name}: wall tv not on a wall"
            assert max(b[3] - b[0], b[4] - b[1]) > 0.7 and min(b[3] - b[0], b[4] - b[1]) < 0.12
    assert n_tv >= len(SEEDS) // 2


def test_room_type_priors(houses: dict[int, Scene]) -> None:
    seen: dict[str, set[str]] = {}
    for s in houses.values():
        types = {r.room_id: r.room_type for r in s.rooms}
        in_room: dict[int, set[str]] = {r.room_id: set() for r in s.rooms}
        for o in s.objects:
            in_room[o.room_id].add(o.category)
            seen.setdefault(o.category, set()).add(types[o.room_id])
            # room_id agrees with where the object is
            x0, y0, x1, y1 = _rect(s.rooms[o.room_id])
            assert x0 <= o.center[0] <= x1 and y0 <= o.center[1] <= y1
        for rid, t in types.items():
            required = {"bedroom": "bed", "bathroom": "toilet", "living room": "couch", "kitchen": "stove"}.get(t)
            if required:
                assert required in in_room[rid], f"{s.name}: {t} {rid} without {required}"
        assert sum(c in {o.category for o in s.objects} for c in GOAL_CATEGORIES) >= 4
    assert seen["bed"] == {"bedroom"}
    assert seen["toilet"] == {"bathroom"} and seen.get("bathtub", {"bathroom"}) == {"bathroom"}
    assert seen["stove"] <= {"kitchen", "living room"} and seen["dining table"] <= {"kitchen", "dining room"}
    assert {"kitchen", "dining room", "bedroom"} & seen["chair"] and len(seen["chair"]) >= 3
    assert len(seen["potted plant"]) >= 4
    assert seen["couch"] <= {"living room", "office"} and "living room" in seen["tv"]


def test_triangle_counts_are_low_poly(houses: dict[int, Scene]) -> None:
    tris = [s.num_triangles for s in houses.values()]
    # v2 houses hold tens of objects per room, so more triangles, but each object stays low-poly.
    assert 2500 <= min(tris) and max(tris) <= 40000
    for s in houses.values():
        object_faces = np.isin(s.face_instance, [o.instance_id for o in s.objects]).sum()
        assert object_faces / len(s.objects) <= 100, s.name


# ---------------------------------------------------------------- free floor


def _free_floor(s: Scene) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Our own raster: room polygons minus walls (open at doors) minus obstacle footprints, eroded."""
    lo, hi = s.bounds
    x = np.arange(lo[0] - 0.2, hi[0] + 0.2, CELL) + CELL / 2
    y = np.arange(lo[1] - 0.2, hi[1] + 0.2, CELL) + CELL / 2
    X, Y = np.meshgrid(x, y)
    inside = np.zeros(X.shape, bool)
    wall = np.zeros(X.shape, bool)
    room_of = np.full(X.shape, -1)
    for r in s.rooms:
        x0, y0, x1, y1 = _rect(r)
        m = (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
        inside |= m
        room_of[m] = r.room_id
        ext = T / 2
        wall |= (X >= x0 - ext) & (X <= x1 + ext) & ((np.abs(Y - y0) <= ext) | (np.abs(Y - y1) <= ext))
        wall |= (Y >= y0 - ext) & (Y <= y1 + ext) & ((np.abs(X - x0) <= ext) | (np.abs(X - x1) <= ext))
    for d in s.doors:
        if d.axis == "x":
            wall &= ~((np.abs(X - d.center[0]) < d.width / 2) & (np.abs(Y - d.center[1]) <= T))
        else:
            wall &= ~((np.abs(Y - d.center[1]) < d.width / 2) & (np.abs(X - d.center[0]) <= T))
    obstacle = np.zeros(X.shape, bool)
    for o in s.objects:
        if o.bounds_max[2] > OBSTACLE_BAND[0] and o.bounds_min[2] < OBSTACLE_BAND[1]:
            obstacle |= (
                (X >= o.bounds_min[0]) & (X <= o.bounds_max[0]) & (Y >= o.bounds_min[1]) & (Y <= o.bounds_max[1])
            )
    free = inside & ~wall & ~obstacle
    clear = ndimage.distance_transform_edt(free) * CELL - CELL / 2 > AGENT_RADIUS
    return clear, room_of, (float(x[0]), float(y[0]))


def test_free_floor_is_connected_across_rooms_and_sized_like_a_home(houses: dict[int, Scene]) -> None:
    in_range = 0
    for s in houses.values():
        clear, room_of, _ = _free_floor(s)
        labels, n = ndimage.label(clear)
        sizes = np.bincount(labels.ravel())[1:]
        main = int(np.argmax(sizes)) + 1
        assert sizes[main - 1] >= 0.95 * clear.sum(), f"{s.name}: free floor split ({sorted(sizes)[-3:]})"
        reached = set(np.unique(room_of[labels == main]).tolist()) - {-1}
        assert reached == {r.room_id for r in s.rooms}, f"{s.name}: rooms {set(range(len(s.rooms))) - reached} cut off"
        area = sizes[main - 1] * CELL**2
        in_range += 40.0 <= area <= 250.0
    assert in_range >= 0.8 * len(houses)


def test_navgrid_from_the_mesh_agrees(houses: dict[int, Scene]) -> None:
    """The simulator's own grid (built from triangles only) finds one floor joining all rooms."""
    for seed in (0, 1):
        s = houses[seed]
        grid = NavGrid.from_scene(s)
        ours, _, _ = _free_floor(s)
        assert 40.0 <= grid.area_m2 <= 250.0
        assert grid.area_m2 == pytest.approx(ours.sum() * CELL**2, rel=0.1)
        for room in s.rooms:
            x0, y0, x1, y1 = _rect(room)
            xy = np.stack(np.meshgrid(np.arange(x0, x1, CELL), np.arange(y0, y1, CELL)), axis=-1).reshape(-1, 2)
            assert grid.is_navigable(xy).any(), f"{s.name}: room {room.room_id} not on the navigable component"
