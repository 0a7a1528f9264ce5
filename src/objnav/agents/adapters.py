"""From the built-in environment to the agent's world: observations and privileged maps.

Frames, each converted in exactly one place here:

- *world*: metres, Z up, headings CCW from +x (the scene and its :class:`NavGrid`);
- *start frame*: the episode's start is the origin, facing +x, y to its left (the pose
  the env reports, :class:`~objnav.types.Observations`);
- *map cells*: the agent's global map, ``col = x / cell_m + G/2``, ``row = y / cell_m +
  G/2`` of the start frame (:mod:`objnav.mapping.state`).

The oracle's ground truth (true obstacles, target footprints, success region) is the
scene's NavGrid resampled into map cells (both 5 cm, the map rotated by the start
heading): a map cell is an obstacle or a target when the NavGrid is one anywhere in it,
navigable or in the success region when the NavGrid is so everywhere in it. Honest
agents never see it; it travels in ``EpisodeInfo.privileged``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from objnav.agents.base import EpisodeInfo, PrivilegedMaps
from objnav.mapping.config import MappingConfig
from objnav.mapping.state import metres_to_cells
from objnav.sim.navgrid import NavGrid
from objnav.task.goals import instance_footprint
from objnav.types import CameraIntrinsics, CameraPose, Observations

# Where a map cell looks the NavGrid up: a quarter cell from its centre, in map-cell units.
SUBSAMPLES = ((-0.25, -0.25), (-0.25, 0.25), (0.25, -0.25), (0.25, 0.25))


def world_to_start(xy: np.ndarray, start_xy: tuple[float, float], start_heading: float) -> np.ndarray:
    """(..., 2) world x, y -> (..., 2) start-frame x, y (rotate by -start_heading about the start)."""
    xy = np.asarray(xy, dtype=np.float64)
    c, s = math.cos(start_heading), math.sin(start_heading)
    dx, dy = xy[..., 0] - start_xy[0], xy[..., 1] - start_xy[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def start_to_world(xy: np.ndarray, start_xy: tuple[float, float], start_heading: float) -> np.ndarray:
    """Inverse of :func:`world_to_start`."""
    xy = np.asarray(xy, dtype=np.float64)
    c, s = math.cos(start_heading), math.sin(start_heading)
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([start_xy[0] + c * x - s * y, start_xy[1] + s * x + c * y], axis=-1)


def world_to_map_cells(
    xy: np.ndarray, start_xy: tuple[float, float], start_heading: float, cfg: MappingConfig
) -> np.ndarray:
    """(..., 2) world x, y -> continuous (..., 2) global-map (row, col); floor() gives the cell."""
    return np.asarray(metres_to_cells(world_to_start(xy, start_xy, start_heading), cfg.cell_m, cfg.global_cells))


def map_cell_centres_world(start_xy: tuple[float, float], start_heading: float, cfg: MappingConfig) -> np.ndarray:
    """(G, G, 2) world x, y of every global-map cell centre."""
    g = cfg.global_cells
    centres = (np.arange(g, dtype=np.float64) + 0.5 - g / 2.0) * cfg.cell_m
    x, y = np.meshgrid(centres, centres)  # x varies along columns, y along rows
    return start_to_world(np.stack([x, y], axis=-1), start_xy, start_heading)


class NavGridResampler:
    """Looks NavGrid rasters up inside every global-map cell (one episode's frame).

    Both grids are 5 cm, but a start on a NavGrid cell centre puts every map cell centre
    on a NavGrid cell boundary, where a single lookup would pick a side by rounding noise.
    So each map cell looks at :data:`SUBSAMPLES` points a quarter cell from its centre:
    :meth:`any` (obstacles, targets: never lost) or :meth:`all` (navigable: never invented).
    """

    def __init__(self, grid: NavGrid, start_xy: tuple[float, float], start_heading: float, cfg: MappingConfig) -> None:
        c, s = math.cos(start_heading), math.sin(start_heading)
        centres = map_cell_centres_world(start_xy, start_heading, cfg)
        self._lookups = []
        for dx, dy in SUBSAMPLES:
            # Offsets are in map cells (start frame); rotate them into the world.
            off = np.array([c * dx - s * dy, s * dx + c * dy]) * cfg.cell_m
            rc = grid.world_to_cell(centres + off)
            inside = grid.in_bounds(rc)
            self._lookups.append((inside, np.where(inside, rc[..., 0], 0), np.where(inside, rc[..., 1], 0)))

    def _samples(self, raster: np.ndarray, outside: bool) -> list[np.ndarray]:
        raster = np.asarray(raster, dtype=bool)
        out = []
        for inside, rows, cols in self._lookups:
            values = raster[rows, cols]
            values[~inside] = outside
            out.append(values)
        return out

    def any(self, raster: np.ndarray, outside: bool = False) -> np.ndarray:
        """(G, G) bool: ``raster`` true at any sample of the cell (``outside`` off the grid)."""
        return np.logical_or.reduce(self._samples(raster, outside))

    def all(self, raster: np.ndarray, outside: bool = False) -> np.ndarray:
        """(G, G) bool: ``raster`` true at every sample of the cell."""
        return np.logical_and.reduce(self._samples(raster, outside))


def privileged_maps(env: Any, cfg: MappingConfig) -> PrivilegedMaps:
    """Ground truth of ``env``'s current episode in the agent's global-map cells.

    ``env`` is an :class:`objnav.task.env.ObjectNavEnv` after ``reset``. Obstacles are the
    NavGrid's obstacle band plus every cell that is not floor (outside the house); the
    planner dilates them by the agent radius like mapped obstacles.
    """
    ep = env.current_episode
    if ep is None:
        raise RuntimeError("privileged_maps: call env.reset() first")
    house = env.houses.get(ep.scene_id)
    grid = house.navgrid
    region = house.goals.region(ep.object_category)
    if region is None:
        raise ValueError(f"episode '{ep.episode_id}': scene '{ep.scene_id}' has no reachable {ep.object_category}")
    start_xy = (float(ep.start_position[0]), float(ep.start_position[1]))
    resample = NavGridResampler(grid, start_xy, float(ep.start_heading), cfg)
    footprints = np.zeros(grid.shape, dtype=bool)
    for obj in region.objects:
        footprints |= instance_footprint(house.scene, obj.instance_id, grid)
    return PrivilegedMaps(
        obstacle=resample.any(grid.obstacle, outside=True) | ~resample.all(grid.floor),
        target=resample.any(footprints),
        success_region=resample.all(region.region),
        navigable=resample.all(grid.navigable),
    )


def episode_info(env: Any, cfg: MappingConfig, privileged: bool = False) -> EpisodeInfo:
    """:class:`EpisodeInfo` of ``env``'s current episode; ground truth only when ``privileged``."""
    ep = env.current_episode
    if ep is None:
        raise RuntimeError("episode_info: call env.reset() first")
    maps = privileged_maps(env, cfg) if privileged else None
    return EpisodeInfo(episode_id=ep.episode_id, goal=ep.goal_index, privileged=maps)


@dataclass(frozen=True)
class ObservationAdapter:
    """Turns the env's observation dict into :class:`Observations` without copying images."""

    intrinsics: CameraIntrinsics
    camera: CameraPose
    depth_range: tuple[float, float]

    @classmethod
    def from_env(cls, env: Any) -> "ObservationAdapter":
        sim = env.sim_cfg
        return cls(env.intrinsics, env.camera, (float(sim.depth_min_m), float(sim.depth_max_m)))

    def __call__(self, obs: Mapping[str, Any]) -> Observations:
        missing = {"rgb", "depth", "pose", "objectgoal"} - set(obs)
        if missing:
            raise KeyError(f"observation dict lacks {sorted(missing)} (has {sorted(obs)})")
        depth = np.asarray(obs["depth"])
        if depth.ndim == 3:
            if depth.shape[-1] != 1:
                raise ValueError(f"observation 'depth' must be (H, W) or (H, W, 1), got {depth.shape}")
            depth = depth[..., 0]
        return Observations(
            rgb=obs["rgb"],
            depth=depth,
            pose=np.asarray(obs["pose"], dtype=np.float64),
            goal=int(obs["objectgoal"]),
            intrinsics=self.intrinsics,
            camera=self.camera,
            semantic=obs.get("semantic"),
            depth_range=self.depth_range,
        )
