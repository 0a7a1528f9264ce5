"""The procedural house generator: determinism, plausible layouts, closed walls, open doors,
furniture that fits, and a free floor that a 0.36 m robot can cross (checked on our own
raster, independently of the generator's bookkeeping)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections import deque

import numpy as np
import pytest
from scipy import ndimage

from objnav.sim.categories import CATEGORIES, DISTRACTOR_CATEGORIES, GOAL_CATEGORIES, STRUCTURE_CATEGORIES, category_id
from objnav.sim.house import GENERATOR_VERSION, HouseConfig, generate_house
from objnav.sim.navgrid import NavGrid
from objnav.sim.scene import Scene

SEEDS = tuple(range(12))
TOUCH_TOL = 1e-4
T = HouseConfig().wall_thickness_m
FRAME = HouseConfig().door_frame_width_m
OBSTACLE_BAND = (0.1, 0.88)
AGENT_RADIUS = 0.18
CELL = 0.05


@pytest.fixture(scope="module")
def houses() -> dict[int, Scene]:
    return {s: generate_house(s) for s in SEEDS}


def _digest(scene: Scene) -> str:
    h = hashlib.sha256()
    for a in (scene.vertices, scene.faces, scene.face_colors, scene.face_semantic, scene.face_instance):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr([(r.room_id, r.room_type, r.polygon) for r in scene.rooms]).encode())
    h.update(repr([(d.center, d.width, d.axis, d.rooms) for d in scene.doors]).encode())
    return h.hexdigest()


def _rect(room) -> tuple[float, float, float, float]:
    p = np.asarray(room.polygon)
    return float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max())


def _instance_boxes(scene: Scene, category: str) -> list[np.ndarray]:
    out = []
    for iid in np.unique(scene.face_instance[scene.face_semantic == category_id(category)]):
        pts = scene.instance_points(int(iid))
        out.append(np.concatenate([pts.min(axis=0), pts.max(axis=0)]))
    return out


def _normals(scene: Scene, mask: np.ndarray) -> np.ndarray:
    tri = scene.vertices[scene.faces[mask]].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


# ---------------------------------------------------------------- determinism


def test_same_seed_gives_identical_scene_and_other_seeds_differ(houses: dict[int, Scene]) -> None:
    again = generate_house(3)
    first = houses[3]
    for name in ("vertices", "faces", "face_colors", "face_semantic", "face_instance"):
        assert np.array_equal(getattr(first, name), getattr(again, name)), name
    assert _digest(first) == _digest(again)
    assert first.metadata == again.metadata
    assert [(o.instance_id, o.category, o.bounds_min, o.bounds_max) for o in first.objects] == [
        (o.instance_id, o.category, o.bounds_min, o.bounds_max) for o in again.objects
    ]
    assert len({_digest(houses[s]) for s in SEEDS}) == len(SEEDS)


def test_determinism_does_not_depend_on_hash_seed(houses: dict[int, Scene]) -> None:
    code = (
        "import hashlib, numpy as np\n"
        "from objnav.sim.house import generate_house\n"
        "s = generate_house(5)\n"
        "h = hashlib.sha256()\n"
        "[h.update(np.ascontiguousarray(a).tobytes()) for a in (s.vertices, s.faces, s.face_colors, s.face_semantic, s.face_instance)]\n"
        "print(h.hexdigest())\n"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    h = hashlib.sha256()
    for a in (
        houses[5].vertices,
        houses[5].faces,
        houses[5].face_colors,
        houses[5].face_semantic,
        houses[5].face_instance,
    ):
        h.update(np.ascontiguousarray(a).tobytes())
    assert out == h.hexdigest()


def test_metadata_and_name(houses: dict[int, Scene]) -> None:
    s = houses[7]
    assert s.name == "house_00007" and generate_house(7, name="mine").name == "mine"
    assert s.metadata["generator"] == "objnav.sim.house" and s.metadata["version"] == GENERATOR_VERSION and s.metadata["seed"] == 7
    assert s.floor_height == 0.0
    mats = s.metadata["materials"]
    assert set(mats["floors"]) == {str(r.room_id) for r in s.rooms}
    # Houses differ in their materials.
    assert len({repr(houses[k].metadata["materials"]) for k in SEEDS}) == len(SEEDS)


# ---------------------------------------------------------------- structure


def test_rooms_polygons_ccw_floor_and_ceiling(houses: dict[int, Scene]) -> None:
    for s in houses.values():
        assert 3 <= len(s.rooms) <= 10
        height = s.metadata["wall_height"]
        assert 2.4 <= height <= 3.0
        area = 0.0
        for room in s.rooms:
            p = np.asarray(room.polygon)
            signed = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
            assert signed > 0
            area += signed
        floor = s.face_semantic == category_id("floor")
        tri = s.vertices[s.faces[floor]].astype(np.float64)
        assert np.all(tri[:, :, 2] == 0.0)
        assert np.all(_normals(s, floor)[:, 2] > 0.999)
        floor_area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        assert floor_area == pytest.approx(area, rel=1e-5)
        ceiling = s.face_semantic == category_id("ceiling")
        assert np.allclose(s.vertices[s.faces[ceiling]][:, :, 2], height, atol=1e-5)
        assert np.all(_normals(s, ceiling)[:, 2] < -0.999)
        walls = _instance_boxes(s, "wall")
        assert max(b[5] for b in walls) == pytest.approx(height, abs=1e-5)
        assert all(abs(min(b[3] - b[0], b[4] - b[1]) - T) < 1e-4 for b in walls)
        # No face other than the floor faces up at z = 0 (the navigable grid looks for those).
        low = np.all(s.vertices[s.faces][:, :, 2] <= 0.02, axis=1)
        up = _normals(s, np.ones(s.num_triangles, bool))[:, 2] > 0.9
        cats = set(s.face_semantic[low & up].tolist())
        assert cats <= {category_id("floor"), category_id("rug")}


def test_doors_connect_every_room_and_respect_corners(houses: dict[int, Scene]) -> None:
    cfg = HouseConfig()
    for s in houses.values():
        rects = {r.room_id: _rect(r) for r in s.rooms}
        adj: dict[int, set[int]] = {r.room_id: set() for r in s.rooms}
        for d in s.doors:
            a, b = d.rooms
            adj[a].add(b)
            adj[b].add(a)
            assert 0.8 - 1e-9 <= d.width <= 1.2 + 1e-9
            ra, rb = rects[a], rects[b]
            cx, cy = d.center
            if d.axis == "x":
                assert cy in (ra[1], ra[3]) and cy in (rb[1], rb[3])
                lo, hi = max(ra[0], rb[0]), min(ra[2], rb[2])
                along = cx
            else:
                assert cx in (ra[0], ra[2]) and cx in (rb[0], rb[2])
                lo, hi = max(ra[1], rb[1]), min(ra[3], rb[3])
                along = cy
            # Frame edge to the inner face of the perpendicular wall: at least the corner margin.
            assert along - d.width / 2 - FRAME - (lo + T / 2) >= cfg.door_corner_margin_m - 1e-6
            assert (hi - T / 2) - (along + d.width / 2 + FRAME) >= cfg.door_corner_margin_m - 1e-6
        seen, todo = {0}, deque([0])
        while todo:
            for nb in adj[todo.popleft()]:
                if nb not in seen:
                    seen.add(nb)
                    todo.append(nb)
        assert seen == set(adj), f"{s.name}: rooms {set(adj) - seen} unreachable"
        assert len(s.doors) >= len(s.rooms) - 1


def test_walls_closed_except_at_door_openings(houses: dict[int, Scene]) -> None:
    """Sample every room edge at knee and head height: each point is inside a wall box or a doorway."""
    for s in list(houses.values())[:6]:
        walls = np.stack(_instance_boxes(s, "wall"))
        frames = np.stack(_instance_boxes(s, "door frame"))
        height = s.metadata["wall_height"]
        for room in s.rooms:
            x0, y0, x1, y1 = _rect(room)
            edges = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
            for (ax, ay), (bx, by) in edges:
                n = int(np.hypot(bx - ax, by - ay) / 0.05) + 1
                for z in (0.5, 1.5, height - 0.1):
                    pts = np.stack([np.linspace(ax, bx, n), np.linspace(ay, by, n), np.full(n, z)], axis=1)
                    in_wall = np.zeros(n, bool)
                    for b in walls:
                        in_wall |= np.all((pts >= b[:3] - 1e-6) & (pts <= b[3:] + 1e-6), axis=1)
                    in_door = np.zeros(n, bool)
                    for d in s.doors:
                        half = d.width / 2 + FRAME + 1e-6
                        if d.axis == "x":
                            in_door |= (np.abs(pts[:, 0] - d.center[0]) <= half) & (
                                np.abs(pts[:, 1] - d.center[1]) < 1e-6
                            )
                        else:
                            in_door |= (np.abs(pts[:, 1] - d.center[1]) <= half) & (
                                np.abs(pts[:, 0] - d.center[0]) < 1e-6
                            )
                    assert np.all(in_wall | in_door), f"{s.name}: hole in wall of room {room.room_id} at z={z}"
                    if z > 2.2:  # above the doors the lintels close the wall
                        in_frame = np.zeros(n, bool)
                        for b in frames:
                            in_frame |= np.all((pts >= b[:3] - 1e-6) & (pts <= b[3:] + 1e-6), axis=1)
                        assert np.all(in_wall | in_frame)
        # Door openings are open: no wall or frame triangle reaches into a clear opening below 1.9 m.
        structure = np.isin(s.face_semantic, [category_id("wall"), category_id("door frame")])
        tri = s.vertices[s.faces[structure]].astype(np.float64)
        tri_boxes = np.concatenate([tri.min(axis=1), tri.max(axis=1)], axis=1)
        for d in s.doors:
            half = d.width / 2 - 0.01
            if d.axis == "x":
                opening = np.array(
                    [d.center[0] - half, d.center[1] - T / 2, 0.0, d.center[0] + half, d.center[1] + T / 2, 1.9]
                )
            else:
                opening = np.array(
                    [d.center[0] - T / 2, d.center[1] - half, 0.0, d.center[0] + T / 2, d.center[1] + half, 1.9]
                )
            inter = np.minimum(tri_boxes[:, 3:], opening[3:]) - np.maximum(tri_boxes[:, :3], opening[:3])
            assert not np.all(inter > 1e-6, axis=1).any(), f"{s.name}: doorway at {d.center} blocked"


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
