"""Success regions of ObjectNav goals and the geodesic fields to them.

For a (scene, category): each target instance's *footprint* is the set of grid cells its
triangles cover when projected on the floor plane -- all heights, so a tv on the wall
counts as much as a bed. Its *success region* is every navigable cell whose geodesic
distance to a footprint cell is within the success distance (1.0 m): the SPEC's "geodesic
distance to the nearest target instance <= 1.0 m". That distance is measured over the
floor with the walls and door frames (in the obstacle height band) as the only barriers:
a chair behind a wall is not within reach, but a tv standing on a cabinet is, from in
front of the cabinet. The category's region is the union over instances. The geodesic field to the region gives the
start distance (SPL's l), the per-step distance (reward, DTS) and success (distance 0).

The category field is the minimum of the per-instance fields, which also tells which
instance is closest. Fields are computed once per (scene, category) by :class:`GoalIndex`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from objnav.sim.categories import GOAL_CATEGORIES
from objnav.sim.categories import category_id
from objnav.embodiment import AGENT_HEIGHT_M, OBSTACLE_MIN_HEIGHT_M, SUCCESS_DISTANCE_M
from objnav.sim.navgrid import NavGrid, fmm_field
from objnav.sim.raster import Grid, band_cells
from objnav.sim.render import build_embree_scene
from objnav.sim.scene import Scene, SceneObject
from objnav.task.episode_types import GoalObject, ViewPoint

# View points for episode files: success-region cells on a lattice of this spacing, at most
# MAX_VIEW_POINTS per instance, each scored by the share of VISIBILITY_SAMPLES points of the
# object in line of sight of a camera at the agent's camera height.
VIEW_POINT_SPACING_M = 0.25
MAX_VIEW_POINTS = 100
VISIBILITY_SAMPLES = 48
VISIBILITY_EPS_M = 0.02
REGION_EPS_M = 1e-9  # a cell centre exactly at the success distance is inside
# What "within 1 m of the object" may not reach through; furniture may be leaned over.
BARRIER_CATEGORIES = ("wall", "door frame")
# Bumped when the success-region definition changes (the dataset's episodes depend on it).
GOAL_REGION_VERSION = 2


def instance_footprint(scene: Scene, instance_id: int, grid: NavGrid) -> np.ndarray:
    """(H, W) bool: cells touched by the floor-plane projection of the instance's triangles."""
    tri = scene.vertices[scene.faces[scene.instance_faces(instance_id)]].astype(np.float64)
    if len(tri) == 0:
        return np.zeros(grid.shape, dtype=bool)
    z = tri[:, :, 2]
    raster = Grid(grid.origin, grid.cell_m, grid.shape)
    return band_cells(raster, tri, float(z.min()) - 1.0, float(z.max()) + 1.0)


def wall_cells(scene: Scene, grid: NavGrid, band_lo_m: float = OBSTACLE_MIN_HEIGHT_M,
               band_hi_m: float = AGENT_HEIGHT_M) -> np.ndarray:
    """(H, W) bool: cells crossed by walls and door frames in the obstacle height band."""
    structure = np.isin(scene.face_semantic, [category_id(c) for c in BARRIER_CATEGORIES])
    tri = scene.vertices[scene.faces[structure]].astype(np.float64)
    raster = Grid(grid.origin, grid.cell_m, grid.shape)
    floor = scene.floor_height
    return band_cells(raster, tri, floor + band_lo_m, floor + band_hi_m)


def region_from_footprint(footprint: np.ndarray, grid: NavGrid, success_distance_m: float,
                          walls: np.ndarray | None = None) -> np.ndarray:
    """Navigable cells within ``success_distance_m`` of the footprint, measured round ``walls``."""
    if not footprint.any():
        return np.zeros_like(footprint)
    barrier = np.zeros_like(footprint) if walls is None else walls & ~footprint
    floor = grid.floor if grid.floor is not None else grid.navigable
    dist = fmm_field((floor | footprint) & ~barrier, footprint, grid.cell_m)
    return grid.navigable & (dist <= success_distance_m + REGION_EPS_M)


@dataclass
class GoalRegion:
    """Success region and geodesic fields of one category in one scene."""

    category: str
    objects: list[SceneObject]
    region: np.ndarray  # (H, W) bool, union over instances
    instance_regions: np.ndarray  # (K, H, W) bool
    instance_fields: np.ndarray  # (K, H, W) float32 metres, inf unreachable
    field_m: np.ndarray  # (H, W) float32 metres, min over instances
    grid: NavGrid
    _euclid: np.ndarray | None = None

    @property
    def reachable(self) -> bool:
        """Whether the region is non-empty and some navigable cell has a finite distance to it."""
        return bool(self.region.any() and np.isfinite(self.field_m[self.grid.navigable]).any())

    def distance(self, x: float, y: float) -> float:
        """Geodesic distance (m) from world point (x, y) to the region; inf off the grid."""
        return float(self.grid.value_at(self.field_m, np.array([x, y], dtype=np.float64)))

    def euclidean_field(self) -> np.ndarray:
        """Straight-line distance (m) from every cell to the nearest region cell."""
        if self._euclid is None:
            self._euclid = ndimage.distance_transform_edt(~self.region, sampling=self.grid.cell_m).astype(np.float32)
        return self._euclid

    def closest_object(self, row: int, col: int) -> SceneObject:
        return self.objects[int(np.argmin(self.instance_fields[:, row, col]))]


@dataclass
class GoalIndex:
    """Goal regions of one scene, computed lazily and cached per category."""

    scene: Scene
    grid: NavGrid
    success_distance_m: float = SUCCESS_DISTANCE_M
    _regions: dict[str, GoalRegion | None] = field(default_factory=dict)
    _embree: Any = None  # line-of-sight queries for view points, built on first use
    _walls: np.ndarray | None = None  # barrier cells for the success regions, on first use

    def region(self, category: str) -> GoalRegion | None:
        """The category's region, or None when the scene has no reachable instance of it."""
        if category not in GOAL_CATEGORIES:
            raise ValueError(f"'{category}' is not a goal category ({', '.join(GOAL_CATEGORIES)})")
        if category not in self._regions:
            self._regions[category] = self._build(category)
        return self._regions[category]

    def _build(self, category: str) -> GoalRegion | None:
        kept, regions, fields = [], [], []
        if self._walls is None:
            self._walls = wall_cells(self.scene, self.grid)
        for obj in self.scene.objects_of(category):
            reg = region_from_footprint(instance_footprint(self.scene, obj.instance_id, self.grid),
                                        self.grid, self.success_distance_m, self._walls)
            if not reg.any():
                continue
            fld = np.asarray(self.grid.geodesic_field(reg), dtype=np.float32)
            if not np.isfinite(fld[self.grid.navigable]).any():
                continue
            kept.append(obj)
            regions.append(reg)
            fields.append(fld)
        if not kept:
            return None
        stack = np.stack(fields)
        masks = np.stack(regions)
        return GoalRegion(category, kept, masks.any(axis=0), masks, stack, stack.min(axis=0), self.grid)

    def present_categories(self) -> list[str]:
        """Goal categories with at least one reachable instance, in GOAL_CATEGORIES order."""
        return [c for c in GOAL_CATEGORIES if self.region(c) is not None]

    def goal_objects(self, category: str, camera_height_m: float) -> tuple[GoalObject, ...]:
        """Habitat-style goals of a category, with view points and their visibility scores."""
        reg = self.region(category)
        if reg is None:
            return ()
        if self._embree is None:
            self._embree = build_embree_scene(self.scene)
        embree = self._embree
        out = []
        for k, obj in enumerate(reg.objects):
            views = self._view_points(obj, reg.instance_regions[k], camera_height_m, embree)
            center = obj.center
            out.append(GoalObject(
                object_id=obj.instance_id,
                object_name=f"{category}_{obj.instance_id}",
                object_category=category,
                position=(float(center[0]), float(center[1]), float(center[2])),
                view_points=views,
                room_id=None if obj.room_id is None else str(obj.room_id),
                room_name=self._room_name(obj.room_id),
            ))
        return tuple(out)

    def _room_name(self, room_id: int | None) -> str | None:
        for room in self.scene.rooms:
            if room.room_id == room_id:
                return room.room_type
        return None

    def _view_points(self, obj: SceneObject, region: np.ndarray, camera_height_m: float, embree) -> tuple[ViewPoint, ...]:
        stride = max(1, int(round(VIEW_POINT_SPACING_M / self.grid.cell_m)))
        rows, cols = np.nonzero(region)
        on_lattice = (rows % stride == 0) & (cols % stride == 0)
        rows, cols = rows[on_lattice], cols[on_lattice]
        if len(rows) > MAX_VIEW_POINTS:
            pick = np.linspace(0, len(rows) - 1, MAX_VIEW_POINTS).round().astype(np.int64)
            rows, cols = rows[pick], cols[pick]
        if len(rows) == 0:
            return ()
        xy = self.grid.cell_to_world(np.stack([rows, cols], axis=-1))
        z = self.scene.floor_height
        eye = np.column_stack([xy, np.full(len(xy), z + camera_height_m)])
        iou = _visibility(self.scene, obj.instance_id, eye, embree)
        center = obj.center
        return tuple(
            ViewPoint((float(p[0]), float(p[1]), float(z)),
                      math.atan2(center[1] - p[1], center[0] - p[0]), float(v))
            for p, v in zip(xy, iou)
        )


def _visibility(scene: Scene, instance_id: int, eyes: np.ndarray, embree) -> np.ndarray:
    """Share of an object's sample points (face centroids) in line of sight of each eye."""
    faces = scene.faces[scene.instance_faces(instance_id)]
    targets = scene.vertices[faces].astype(np.float64).mean(axis=1)
    if len(targets) > VISIBILITY_SAMPLES:
        targets = targets[np.linspace(0, len(targets) - 1, VISIBILITY_SAMPLES).round().astype(np.int64)]
    origins = np.repeat(eyes, len(targets), axis=0)
    vec = np.tile(targets, (len(eyes), 1)) - origins
    length = np.linalg.norm(vec, axis=1)
    dirs = vec / np.maximum(length, 1e-9)[:, None]
    hit = embree.run(origins.astype(np.float32), dirs.astype(np.float32), output=1)
    prim = hit["primID"]
    inst = np.where(prim >= 0, scene.face_instance[np.maximum(prim, 0)], 0)
    seen = (inst == instance_id) | (hit["tfar"] >= length - VISIBILITY_EPS_M)
    return seen.reshape(len(eyes), len(targets)).mean(axis=1)
