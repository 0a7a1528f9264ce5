"""The in-memory scene: one labelled triangle soup plus the house's layout.

World frame (used everywhere inside objnav): metres, right-handed, **Z up**, the floor at
``floor_height`` (0 for generated houses); x and y span the floor plan. Headings are
angles in the x-y plane, counter-clockwise from +x. glTF files (+Y up) and Habitat
episode files (+Y up, agent facing -Z) are converted once, at the file boundary
(:mod:`objnav.sim.gltf_io`, :mod:`objnav.task.episodes`).

Every triangle carries an RGB colour, a semantic id (:mod:`objnav.sim.categories`) and
an instance id. Instance 0 is reserved for "no hit"; structural parts (walls, floor,
ceiling, door frames) get instance ids too, and objects list only the non-structural ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from objnav.sim.categories import CATEGORIES, STRUCTURE_CATEGORIES, category_id
from objnav.sim.textures import texture_of


@dataclass
class SceneObject:
    """One labelled object instance (a chair, a bed ...)."""

    instance_id: int
    category: str
    bounds_min: tuple[float, float, float]
    bounds_max: tuple[float, float, float]
    room_id: int | None = None

    @property
    def center(self) -> np.ndarray:
        return (np.asarray(self.bounds_min) + np.asarray(self.bounds_max)) / 2.0


@dataclass
class Room:
    """A typed room; ``polygon`` is its floor outline (N x 2, metres, counter-clockwise)."""

    room_id: int
    room_type: str
    polygon: list[tuple[float, float]]


@dataclass
class Door:
    """A doorway: centre on the floor plan, width, wall direction and the rooms it joins."""

    center: tuple[float, float]
    width: float
    axis: str  # "x" when the wall runs along x, "y" when it runs along y
    rooms: tuple[int, int]


@dataclass
class Scene:
    """A labelled triangle mesh (Z up) and, when known, its layout.

    ``objects`` holds the non-structural instances with their bounds; structural parts
    are known only through ``face_semantic`` / ``face_instance``.
    """

    name: str
    vertices: np.ndarray  # (V, 3) float32, metres, Z up
    faces: np.ndarray  # (F, 3) int32
    face_colors: np.ndarray  # (F, 3) uint8
    face_semantic: np.ndarray  # (F,) uint8, ids into CATEGORIES
    face_instance: np.ndarray  # (F,) int32, 0 reserved for "no hit"
    objects: list[SceneObject] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    floor_height: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)
    face_texture: np.ndarray | None = None  # (F,) uint8, ids into objnav.sim.textures.TEXTURES; None: plain

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32)
        self.face_colors = np.ascontiguousarray(self.face_colors, dtype=np.uint8)
        self.face_semantic = np.ascontiguousarray(self.face_semantic, dtype=np.uint8)
        self.face_instance = np.ascontiguousarray(self.face_instance, dtype=np.int32)
        n = len(self.faces)
        if self.face_texture is None:
            self.face_texture = np.zeros(n, dtype=np.uint8)
        self.face_texture = np.ascontiguousarray(self.face_texture, dtype=np.uint8)
        for name in ("face_colors", "face_semantic", "face_instance", "face_texture"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"scene '{self.name}': {name} has {len(getattr(self, name))} rows, faces {n}")

    @property
    def num_triangles(self) -> int:
        return len(self.faces)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def objects_of(self, category: str) -> list[SceneObject]:
        return [o for o in self.objects if o.category == category]

    def instance_faces(self, instance_id: int) -> np.ndarray:
        """Indices of the triangles of one instance."""
        return np.flatnonzero(self.face_instance == instance_id)

    def instance_points(self, instance_id: int) -> np.ndarray:
        """Vertices (K x 3) of one instance, e.g. to find the floor cells near an object."""
        return self.vertices[np.unique(self.faces[self.instance_faces(instance_id)])]


class SceneBuilder:
    """Accumulates labelled mesh parts into a :class:`Scene`.

    Parts of one object share an instance id (a chair's seat, back and legs); each call
    to :meth:`new_instance` reserves the next id.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._verts: list[np.ndarray] = []
        self._faces: list[np.ndarray] = []
        self._colors: list[np.ndarray] = []
        self._sem: list[np.ndarray] = []
        self._inst: list[np.ndarray] = []
        self._tex: list[np.ndarray] = []
        self._count = 0
        self._next_instance = 1
        self.instance_category: dict[int, str] = {}
        self.instance_room: dict[int, int | None] = {}

    def new_instance(self, category: str, room_id: int | None = None) -> int:
        """Reserve an instance id for an object or structural part of ``category``."""
        category_id(category)  # validates the name
        iid = self._next_instance
        self._next_instance += 1
        self.instance_category[iid] = category
        self.instance_room[iid] = room_id
        return iid

    def add(self, vertices: np.ndarray, faces: np.ndarray, color: Any, instance_id: int,
            texture: Any = None) -> None:
        """Add triangles of one instance; ``color`` is one RGB triple or one per face (0-255).

        ``texture`` is one texture id or one per face (default: the colour's own, see
        :func:`objnav.sim.textures.texture_of`, else plain).
        """
        vertices = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
        faces = np.asarray(faces, dtype=np.int32).reshape(-1, 3)
        colors = np.asarray(color, dtype=np.float64)
        colors = np.broadcast_to(colors if colors.ndim == 2 else colors[None], (len(faces), 3))
        category = self.instance_category[instance_id]
        self._verts.append(vertices)
        self._faces.append(faces + self._count)
        self._colors.append(np.clip(np.round(colors), 0, 255).astype(np.uint8))
        self._sem.append(np.full(len(faces), category_id(category), dtype=np.uint8))
        self._inst.append(np.full(len(faces), instance_id, dtype=np.int32))
        texture = texture_of(color) if texture is None else texture
        self._tex.append(np.broadcast_to(np.asarray(texture, dtype=np.uint8), (len(faces),)).copy())
        self._count += len(vertices)

    def build(self, **layout: Any) -> Scene:
        """Finish the scene; ``layout`` passes rooms, doors, floor_height and metadata."""
        if not self._faces:
            raise ValueError(f"scene '{self.name}' has no triangles")
        vertices = np.concatenate(self._verts)
        faces = np.concatenate(self._faces)
        inst = np.concatenate(self._inst)
        objects = objects_from_faces(vertices, faces, inst, self.instance_category, self.instance_room)
        return Scene(
            name=self.name,
            vertices=vertices,
            faces=faces,
            face_colors=np.concatenate(self._colors),
            face_semantic=np.concatenate(self._sem),
            face_instance=inst,
            objects=objects,
            face_texture=np.concatenate(self._tex),
            **layout,
        )


def objects_from_faces(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_instance: np.ndarray,
    instance_category: dict[int, str],
    instance_room: dict[int, int | None] | None = None,
) -> list[SceneObject]:
    """Derive the non-structural objects and their bounds from labelled triangles."""
    objects = []
    for iid in sorted(instance_category):
        category = instance_category[iid]
        if category in STRUCTURE_CATEGORIES or category not in CATEGORIES:
            continue
        tri = faces[face_instance == iid]
        if len(tri) == 0:
            continue
        pts = vertices[np.unique(tri)]
        objects.append(
            SceneObject(
                instance_id=int(iid),
                category=category,
                bounds_min=tuple(float(v) for v in pts.min(axis=0)),
                bounds_max=tuple(float(v) for v in pts.max(axis=0)),
                room_id=(instance_room or {}).get(iid),
            )
        )
    return objects
