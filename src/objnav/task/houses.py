"""Per-house assets for the task: scene, navigable grid, goal regions and renderer, cached.

The navigable grid is always derived from the mesh (:meth:`NavGrid.from_scene`); since that
takes a while for a whole house, it is cached beside the scene as ``<name>.navgrid.npz``,
stamped with the SHA-256 of the ``.glb`` and the body/grid settings. A stale or foreign
cache is ignored and rebuilt, so deleting or keeping it never changes a result.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.sim.scene_source import DEFAULT_SETTINGS, SceneSettings, load_any_scene
from objnav.sim.glb import SceneFileError
from objnav.sim.navgrid import NavGrid
from objnav.sim.render import Renderer, texture_seed
from objnav.sim.scene import Scene
from objnav.fileio import write_npz
from objnav.task.goals import GoalIndex

NAVGRID_SUFFIX = ".navgrid.npz"
NAVGRID_CACHE_VERSION = 1


def navgrid_path(scene_path: Path) -> Path:
    return scene_path.with_name(scene_path.stem + NAVGRID_SUFFIX)


def navgrid_key(scene_path: Path, sim_cfg: SimConfig, body: Embodiment) -> str:
    """What a cached grid depends on: the mesh file's bytes and the body/grid settings."""
    params = {
        "version": NAVGRID_CACHE_VERSION,
        "agent_radius_m": body.agent_radius_m,
        "agent_height_m": body.agent_height_m,
        "cell_m": sim_cfg.nav_cell_m,
        "obstacle_min_height_m": body.obstacle_min_height_m,
        "glb_sha256": hashlib.sha256(Path(scene_path).read_bytes()).hexdigest(),
    }
    return json.dumps(params, sort_keys=True)


def build_navgrid(scene: Scene, sim_cfg: SimConfig, body: Embodiment) -> NavGrid:
    return NavGrid.from_scene(
        scene,
        agent_radius_m=body.agent_radius_m,
        agent_height_m=body.agent_height_m,
        cell_m=sim_cfg.nav_cell_m,
        obstacle_min_height_m=body.obstacle_min_height_m,
    )


def load_cached_navgrid(scene_path: Path, sim_cfg: SimConfig, body: Embodiment) -> NavGrid | None:
    """The cached grid if present and made from this very mesh with these settings."""
    path = navgrid_path(scene_path)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != navgrid_key(scene_path, sim_cfg, body):
                return None
            return NavGrid(
                navigable=z["navigable"], origin=tuple(z["origin"].tolist()), cell_m=float(z["cell_m"]),
                floor_height=float(z["floor_height"]), floor=z["floor"], obstacle=z["obstacle"],
            )
    except (OSError, KeyError, ValueError):
        return None  # unreadable cache: rebuild from the mesh


def save_navgrid(grid: NavGrid, scene_path: Path, sim_cfg: SimConfig, body: Embodiment) -> None:
    write_npz(navgrid_path(scene_path), {
        "key": np.array(navgrid_key(scene_path, sim_cfg, body)),
        "navigable": grid.navigable,
        "floor": grid.floor,
        "obstacle": grid.obstacle,
        "origin": np.asarray(grid.origin, dtype=np.float64),
        "cell_m": np.float64(grid.cell_m),
        "floor_height": np.float64(grid.floor_height),
    })


def navgrid_for(scene: Scene, scene_path: Path, sim_cfg: SimConfig, body: Embodiment,
                write_cache: bool = True) -> NavGrid:
    """Cached grid of ``scene`` (loaded from ``scene_path``), rebuilt from the mesh if needed."""
    grid = load_cached_navgrid(scene_path, sim_cfg, body)
    if grid is None:
        grid = build_navgrid(scene, sim_cfg, body)
        if write_cache:
            save_navgrid(grid, scene_path, sim_cfg, body)
    return grid


@dataclass
class House:
    """Everything the task needs about one scene; the renderer is built on first use."""

    scene_id: str
    scene: Scene
    navgrid: NavGrid
    goals: GoalIndex
    sim_cfg: SimConfig
    _renderer: Renderer | None = field(default=None, repr=False)

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            self._renderer = Renderer.from_config(self.scene, self.sim_cfg, seed=texture_seed(self.scene))
        return self._renderer


class HouseCache:
    """Loads houses by ``scene_id`` (relative to ``scenes_dir``), keeping the last few.

    Any supported scene format loads (:func:`objnav.sim.scene_source.load_any_scene`, with
    the dataset's ``scene_settings``: up axis, category map).

    It reads navgrid caches but by default never writes them: only the dataset builder
    does, so envs with other body settings (or many workers at once) leave the dataset's
    files alone and rebuild their grid in memory instead.
    """

    def __init__(
        self,
        scenes_dir: Path | str,
        sim_cfg: SimConfig,
        body: Embodiment | None = None,
        max_houses: int = 2,
        write_navgrid_cache: bool = False,
        scene_settings: SceneSettings = DEFAULT_SETTINGS,
    ) -> None:
        if max_houses < 1:
            raise ValueError(f"max_houses must be >= 1, got {max_houses}")
        self.scenes_dir = Path(scenes_dir)
        self.sim_cfg = sim_cfg
        self.body = body or Embodiment()
        self.max_houses = max_houses
        self.write_navgrid_cache = write_navgrid_cache
        self.scene_settings = scene_settings
        self._houses: OrderedDict[str, House] = OrderedDict()

    def get(self, scene_id: str) -> House:
        house = self._houses.get(scene_id)
        if house is None:
            house = self._load(scene_id)
            self._houses[scene_id] = house
            while len(self._houses) > self.max_houses:
                self._houses.popitem(last=False)
        self._houses.move_to_end(scene_id)
        return house

    def _load(self, scene_id: str) -> House:
        path = self.scenes_dir / scene_id
        if not path.is_file():
            raise SceneFileError(f"{path}: scene of '{scene_id}' not found under {self.scenes_dir}", file=path)
        scene = load_any_scene(path, self.scene_settings, self.scenes_dir)
        grid = navgrid_for(scene, path, self.sim_cfg, self.body, self.write_navgrid_cache)
        return House(scene_id, scene, grid, GoalIndex(scene, grid, self.body.success_distance_m), self.sim_cfg)
