"""Small hand-made box scenes for tests (anyone may reuse them).

Everything is built with :class:`objnav.sim.scene.SceneBuilder` in the world frame (Z up,
metres, floor at z = 0), so the numbers a test expects can be worked out by hand: a room
``make_room_scene(4, 6)`` has an empty interior of exactly [0, 4] x [0, 6].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from objnav.sim.scene import Room, Scene, SceneBuilder

WALL_HEIGHT_M = 2.5
WALL_THICKNESS_M = 0.1
WALL_COLOR = (200, 200, 190)
FLOOR_COLOR = (120, 90, 60)
CEILING_COLOR = (240, 240, 240)

# Outward-wound triangles of a box whose corners are indexed by bits (x, y, z).
_BOX_FACES = np.array(
    [
        [0, 2, 3], [0, 3, 1],  # z = lo (normal -z)
        [4, 5, 7], [4, 7, 6],  # z = hi (normal +z)
        [0, 1, 5], [0, 5, 4],  # y = lo (normal -y)
        [2, 6, 7], [2, 7, 3],  # y = hi (normal +y)
        [0, 4, 6], [0, 6, 2],  # x = lo (normal -x)
        [1, 3, 7], [1, 7, 5],  # x = hi (normal +x)
    ],
    dtype=np.int32,
)


def box_mesh(lo: Sequence[float], hi: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and outward-facing triangles (12, 3) of an axis-aligned box."""
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    bits = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)])
    vertices = np.where(bits == 1, hi_a, lo_a)
    return vertices, _BOX_FACES.copy()


def box(builder: SceneBuilder, lo: Sequence[float], hi: Sequence[float], color: Sequence[int], iid: int) -> None:
    """Add an axis-aligned box (lo, hi corners, metres) to instance ``iid``."""
    vertices, faces = box_mesh(lo, hi)
    builder.add(vertices, faces, color, iid)


def quad(builder: SceneBuilder, lo: Sequence[float], hi: Sequence[float], z: float, color: Sequence[int], iid: int, up: bool = True) -> None:
    """Add a horizontal rectangle at height ``z`` facing up (floor) or down (ceiling)."""
    (x0, y0), (x1, y1) = lo, hi
    vertices = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    faces = np.array([[0, 1, 2], [0, 2, 3]]) if up else np.array([[0, 2, 1], [0, 3, 2]])
    builder.add(vertices, faces, color, iid)


def make_room_scene(
    width: float = 4.0,
    depth: float = 6.0,
    *,
    wall_height: float = WALL_HEIGHT_M,
    wall_thickness: float = WALL_THICKNESS_M,
    inner_walls: Sequence[tuple[tuple[float, float], tuple[float, float]]] = (),
    objects: Sequence[tuple[str, Sequence[float], Sequence[float]]] = (),
    ceiling: bool = True,
    name: str = "room",
) -> Scene:
    """One closed room with an empty interior [0, width] x [0, depth].

    Outer walls stand outside the interior (thickness ``wall_thickness``) on a floor that
    runs under them. ``inner_walls`` are 2-D boxes ((x0, y0), (x1, y1)) extruded to the
    wall height; ``objects`` are (category, lo xyz, hi xyz) boxes, one instance each.
    """
    b = SceneBuilder(name)
    t = wall_thickness
    floor_id = b.new_instance("floor", room_id=0)
    quad(b, (-t, -t), (width + t, depth + t), 0.0, FLOOR_COLOR, floor_id)
    if ceiling:
        ceiling_id = b.new_instance("ceiling", room_id=0)
        quad(b, (-t, -t), (width + t, depth + t), wall_height, CEILING_COLOR, ceiling_id, up=False)
    outer = [
        ((-t, -t), (width + t, 0.0)),
        ((-t, depth), (width + t, depth + t)),
        ((-t, 0.0), (0.0, depth)),
        ((width, 0.0), (width + t, depth)),
    ]
    for (x0, y0), (x1, y1) in [*outer, *inner_walls]:
        wid = b.new_instance("wall", room_id=0)
        box(b, (x0, y0, 0.0), (x1, y1, wall_height), WALL_COLOR, wid)
    for i, (category, lo, hi) in enumerate(objects):
        iid = b.new_instance(category, room_id=0)
        box(b, lo, hi, ((37 * i) % 256, (91 * i + 60) % 256, (53 * i + 120) % 256), iid)
    room = Room(room_id=0, room_type="living room", polygon=[(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)])
    return b.build(rooms=[room], floor_height=0.0, metadata={"source": "tests.scenes_helpers"})
