"""Episodes from a user's Habitat file, checked against their scenes; success from view points.

Habitat's ObjectNav goals list, per goal object, *view points*: navigable poses from which
the object is seen. Habitat scores success as "within ``success_distance`` of a view
point" (0.1 m in habitat-lab's ``config/habitat/task/objectnav.yaml``), so a goal with view
points has the success region of :func:`view_point_region`: every navigable cell within
:data:`VIEW_POINT_SUCCESS_M` of one of them (per goal object; the union over objects).
Otherwise the region is objnav's own, from the labelled instances
(:class:`objnav.task.goals.GoalIndex`). Which one an episode uses is the
``success_region`` setting: ``instances``, ``view_points`` or ``auto`` (view points where
the episode's goals carry them); :func:`region_kind` says which applied.

:func:`check_episodes` is the one pass over a user's episodes before anything runs: the
scene exists, the goal category has a reachable region there, the start is on the
navigable area (a start within :data:`START_SNAP_M` of it, as Habitat's navmesh and our
eroded grid differ by a few centimetres, moves to the nearest navigable cell centre), and
the optional ``info`` distances are filled in from the grid. A ``scene_id`` that starts
with habitat-lab's ``data/scene_datasets/`` is read relative to the scenes folder without
it, as habitat-lab does. Every problem is an
:class:`~objnav.task.episodes.EpisodeFileError` naming the file, episode and field.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.sim.navgrid import NavGrid
from objnav.sim.scene import Scene, SceneObject
from objnav.sim.scene_source import SceneSettings
from objnav.sim.glb import SceneFileError
from objnav.task.config import AUTO, INSTANCES, SUCCESS_REGIONS, VIEW_POINTS
from objnav.task.episode_types import Episode, GoalObject
from objnav.task.episodes import EpisodeFileError
from objnav.task.goals import GoalRegion
from objnav.task.houses import House, HouseCache

VIEW_POINT_SUCCESS_M = 0.1
START_SNAP_M = 0.1
# A start this far above or below the scene's floor is on another storey (storeys are ~2.5 m).
START_HEIGHT_TOL_M = 0.5
# habitat-lab strips this prefix from scene_ids before joining its scenes_dir (pointnav_dataset.py).
HABITAT_SCENE_PREFIX = "data/scene_datasets/"


def region_kind(ep: Episode, mode: str) -> str:
    """``instances`` or ``view_points``: which success region ``ep`` gets under ``mode``."""
    if mode not in SUCCESS_REGIONS:
        raise ValueError(f"success_region must be one of {SUCCESS_REGIONS}, got {mode!r}")
    if mode == INSTANCES:
        return INSTANCES
    has_views = any(g.view_points for g in ep.goals)
    if mode == VIEW_POINTS and not has_views:
        raise ValueError(f"episode '{ep.episode_id}': success_region=view_points but its goals have no view points")
    return VIEW_POINTS if has_views else INSTANCES


def _disk_mask(grid: NavGrid, xy: np.ndarray, radius_m: float) -> np.ndarray:
    """(H, W) bool: cells whose centre lies within ``radius_m`` of any point of ``xy`` (N, 2)."""
    mask = np.zeros(grid.shape, dtype=bool)
    reach = int(math.ceil(radius_m / grid.cell_m)) + 1
    offsets = np.arange(-reach, reach + 1)
    dr, dc = np.meshgrid(offsets, offsets, indexing="ij")
    for rc, p in zip(grid.world_to_cell(xy), xy):
        cells = np.stack([rc[0] + dr.ravel(), rc[1] + dc.ravel()], axis=-1)
        centres = grid.cell_to_world(cells)
        near = np.hypot(centres[:, 0] - p[0], centres[:, 1] - p[1]) <= radius_m
        inside = grid.in_bounds(cells) & near
        mask[cells[inside, 0], cells[inside, 1]] = True
    return mask


def _goal_object(scene: Scene, goal: GoalObject) -> SceneObject:
    for obj in scene.objects:
        if obj.instance_id == goal.object_id:
            return obj
    p = tuple(float(v) for v in goal.position)
    return SceneObject(goal.object_id, goal.object_category, p, p)


def view_point_region(scene: Scene, grid: NavGrid, goals: Sequence[GoalObject],
                      radius_m: float = VIEW_POINT_SUCCESS_M) -> GoalRegion | None:
    """The success region of Habitat view points (None when none of them is reachable)."""
    kept, masks, fields = [], [], []
    for goal in goals:
        if not goal.view_points:
            continue
        xy = np.array([v.position[:2] for v in goal.view_points], dtype=np.float64)
        mask = _disk_mask(grid, xy, radius_m) & grid.navigable
        if not mask.any():
            continue
        fld = np.asarray(grid.geodesic_field(mask), dtype=np.float32)
        kept.append(_goal_object(scene, goal))
        masks.append(mask)
        fields.append(fld)
    if not kept:
        return None
    stack, regions = np.stack(fields), np.stack(masks)
    return GoalRegion(goals[0].object_category, kept, regions.any(axis=0), regions, stack, stack.min(axis=0), grid)


def episode_region(house: House, ep: Episode, mode: str) -> GoalRegion | None:
    """The success region of ``ep`` in ``house`` under ``mode`` (see :func:`region_kind`)."""
    if region_kind(ep, mode) == VIEW_POINTS:
        return view_point_region(house.scene, house.navgrid, ep.goals)
    return house.goals.region(ep.object_category)


def check_episodes(episodes: Sequence[Episode], source: Path | str | Mapping[tuple[str, str], Path],
                   houses: HouseCache, mode: str = AUTO) -> list[Episode]:
    """The episodes, checked against their scenes, starts snapped and ``info`` filled in.

    ``source`` names the file in errors: one name, or (scene_id, episode_id) -> file.
    """
    out = []
    regions: dict[tuple[str, str, str], GoalRegion | None] = {}  # one per scene, goals and region kind
    for ep in episodes:
        file = source.get((ep.scene_id, ep.episode_id), "episodes") if isinstance(source, Mapping) else source
        where = f"{file}: episode '{ep.episode_id}'"
        if ep.scene_id.startswith(HABITAT_SCENE_PREFIX) and not (houses.scenes_dir / ep.scene_id).is_file():
            ep = replace(ep, scene_id=ep.scene_id[len(HABITAT_SCENE_PREFIX):])
        try:
            house = houses.get(ep.scene_id)
        except FileNotFoundError:
            raise EpisodeFileError(f"{where}: field 'scene_id': '{ep.scene_id}' not found under "
                                   f"{houses.scenes_dir}") from None
        except SceneFileError as err:
            raise EpisodeFileError(f"{where}: field 'scene_id': {err}") from None
        key = (ep.scene_id, ep.goals_key, region_kind(ep, mode))
        if key not in regions:
            regions[key] = episode_region(house, ep, mode)
        region = regions[key]
        if region is None:
            raise EpisodeFileError(f"{where}: field 'object_category': scene '{ep.scene_id}' has no reachable "
                                   f"'{ep.object_category}' ({region_kind(ep, mode).replace('_', ' ')})")
        out.append(_completed(ep, house.navgrid, region, where))
    return out


def _completed(ep: Episode, grid: NavGrid, region: GoalRegion, where: str) -> Episode:
    if abs(ep.start_position[2] - grid.floor_height) > START_HEIGHT_TOL_M:
        raise EpisodeFileError(f"{where}: field 'start_position': height {ep.start_position[2]:.2f} m is not the "
                               f"floor objnav navigates in '{ep.scene_id}' ({grid.floor_height:.2f} m; one floor "
                               "per scene)")
    xy = np.array(ep.start_position[:2], dtype=np.float64)
    if not grid.is_navigable(xy):
        snapped = grid.snap(xy)
        if float(np.hypot(*(snapped - xy))) > START_SNAP_M:
            raise EpisodeFileError(f"{where}: field 'start_position' {list(ep.start_position)} is off the "
                                   f"navigable area of '{ep.scene_id}' (more than {START_SNAP_M} m from it)")
        xy = snapped
    distance = region.distance(float(xy[0]), float(xy[1]))
    if not math.isfinite(distance):
        raise EpisodeFileError(f"{where}: field 'start_position': no path to any '{ep.object_category}' goal")
    row, col = (int(v) for v in grid.world_to_cell(xy))
    geo = ep.geodesic_distance if math.isfinite(ep.geodesic_distance) else distance
    euc = ep.euclidean_distance if math.isfinite(ep.euclidean_distance) else float(region.euclidean_field()[row, col])
    closest = ep.closest_goal_object_id
    if closest is None:
        closest = region.closest_object(row, col).instance_id
    return replace(ep, start_position=(float(xy[0]), float(xy[1]), float(ep.start_position[2])),
                   geodesic_distance=geo, euclidean_distance=euc, closest_goal_object_id=closest)


def scene_houses(scenes_dir: Path, settings: SceneSettings, sim_cfg: SimConfig, body: Embodiment) -> HouseCache:
    """A house cache for a user's scenes folder (reads only: no cache is written there)."""
    return HouseCache(scenes_dir, sim_cfg, body, max_houses=2, write_navgrid_cache=False,
                      scene_settings=settings)
