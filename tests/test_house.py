"""The procedural house generator's structure: determinism, plausible layouts, closed walls
and open doors.

Furniture and the free floor between it are tested in test_house_furniture.py.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections import deque

import numpy as np
import pytest

from house_helpers import FRAME, SEEDS, T, _rect, houses  # noqa: F401 (fixture)
from objnav.sim.categories import category_id
from objnav.sim.house import GENERATOR_VERSION, HouseConfig, generate_house
from objnav.sim.scene import Scene


def _digest(scene: Scene) -> str:
    h = hashlib.sha256()
    for a in (scene.vertices, scene.faces, scene.face_colors, scene.face_semantic, scene.face_instance):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr([(r.room_id, r.room_type, r.polygon) for r in scene.rooms]).encode())
    h.update(repr([(d.center, d.width, d.axis, d.rooms) for d in scene.doors]).encode())
    return h.hexdigest()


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
