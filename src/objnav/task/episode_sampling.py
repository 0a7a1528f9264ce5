"""``objnav episodes make``: ObjectNav episodes for any folder of scenes, in Habitat's format.

Every scene under the folder (:func:`objnav.sim.scene_source.find_scenes`: labelled glTF,
objnav's houses, HM3D-Semantics) gets episodes by the built-in rules of
:mod:`objnav.task.sampling` (navigable start, goal category present and reachable,
geodesic start distance in [1.5, 30] m, straight-line starts under-sampled). A scene with
no reachable goal category yields none, with a warning. ``scene_id`` s are relative to the
folder, as Habitat's are to its ``scenes_dir``; the file is what habitat-lab's
``ObjectNavDatasetV1`` reads.

View points are written densely enough for Habitat's scoring: on a lattice as fine as the
0.1 m discs of :mod:`objnav.task.habitat_episodes` around them (every cell is then within
0.1 / sqrt 2 m of a lattice point, so the discs cover the success region), at most
:data:`MAX_VIEW_POINTS` per object. Evaluating the file with view points or with
instances then scores the same region up to the lattice's edge.
"""

from __future__ import annotations

import warnings
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.sim.scene_source import SceneSettings, find_scenes, load_any_scene
from objnav.task import sampling
from objnav.task.episode_types import Episode
from objnav.task.goals import GoalIndex
from objnav.task.habitat_episodes import VIEW_POINT_SUCCESS_M
from objnav.task.houses import build_navgrid

VIEW_POINT_SPACING_M = VIEW_POINT_SUCCESS_M
MAX_VIEW_POINTS = 2500  # a bed's 1 m region is about 12 m2: 1200 points at 0.1 m
DEFAULT_EPISODES_PER_SCENE = 50


class NoEpisodesWarning(UserWarning):
    """A scene yielded no episode (no reachable goal category within the distance range)."""


def make_episodes(scenes_dir: Path | str, episodes_per_scene: int = DEFAULT_EPISODES_PER_SCENE, seed: int = 0,
                  sim_cfg: SimConfig | None = None, settings: SceneSettings = SceneSettings(),
                  body: Embodiment | None = None) -> list[Episode]:
    """Episodes for every scene under ``scenes_dir``; deterministic in (seed, scene_id)."""
    scenes_dir = Path(scenes_dir)
    sim_cfg, body = sim_cfg or SimConfig(), body or Embodiment()
    scene_ids = find_scenes(scenes_dir)
    if not scene_ids:
        raise ValueError(f"{scenes_dir}: no .glb scene found")
    out: list[Episode] = []
    for scene_id in scene_ids:
        scene = load_any_scene(scenes_dir / scene_id, settings, scenes_dir)
        grid = build_navgrid(scene, sim_cfg, body)
        goals = GoalIndex(scene, grid, body.success_distance_m)
        rng = np.random.default_rng([seed, zlib.crc32(scene_id.encode("utf-8"))])
        try:
            eps = sampling.sample_episodes(scene, grid, episodes_per_scene, rng, scene_id=scene_id, goals=goals,
                                           camera_height_m=body.camera_height_m)
        except ValueError as err:
            warnings.warn(f"{scenes_dir / scene_id}: no episodes: {err}", NoEpisodesWarning, stacklevel=2)
            continue
        dense = {c: goals.goal_objects(c, body.camera_height_m, VIEW_POINT_SPACING_M, MAX_VIEW_POINTS)
                 for c in {e.object_category for e in eps}}
        out.extend(replace(e, goals=dense[e.object_category]) for e in eps)
    if not out:
        raise ValueError(f"{scenes_dir}: no scene has a reachable goal category ({len(scene_ids)} scenes)")
    return out
