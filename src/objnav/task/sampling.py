"""Sampling ObjectNav episodes in one scene (SPEC section 2).

Rules: the start is a navigable cell centre connected to the goal; the target category has a
reachable instance in the house; the geodesic start distance to the success region lies in
[1.5, 30] m (always finite); start headings are uniform; categories are balanced -- every
category present gets n // k episodes and the remainder goes to randomly chosen ones.

Easy episodes: a start whose geodesic/Euclidean ratio is below 1.05 (a straight line to the
goal) is kept only with probability 0.5 and otherwise re-drawn, so straight episodes are
under-sampled without being excluded (Habitat's PointNav generator rejects them much more
aggressively; ObjectNav starts are mostly in other rooms anyway). After
MAX_DRAWS_PER_EPISODE draws the last one is kept, so a house with only straight paths still
yields episodes. ``dataset_stats`` reports the resulting share with ratio >= 1.05.
"""

from __future__ import annotations

import math
from pathlib import PurePosixPath

import numpy as np

from objnav.sim.categories import goal_index
from objnav.embodiment import CAMERA_HEIGHT_M
from objnav.sim.navgrid import NavGrid
from objnav.sim.scene import Scene
from objnav.task.episode_types import Episode, GoalObject
from objnav.task.goals import GoalIndex, GoalRegion

MIN_GEODESIC_M = 1.5
MAX_GEODESIC_M = 30.0
RATIO_THRESHOLD = 1.05
STRAIGHT_KEEP_PROB = 0.5
MAX_DRAWS_PER_EPISODE = 50


def category_quota(categories: list[str], n: int, rng: np.random.Generator) -> list[str]:
    """A shuffled list of n categories, as balanced as possible."""
    k = len(categories)
    counts = [n // k] * k
    for i in rng.permutation(k)[: n % k]:
        counts[int(i)] += 1
    order = [c for c, m in zip(categories, counts) for _ in range(m)]
    return [order[int(i)] for i in rng.permutation(len(order))]


def sample_episodes(
    scene: Scene,
    navgrid: NavGrid,
    n: int,
    rng: np.random.Generator,
    *,
    scene_id: str | None = None,
    goals: GoalIndex | None = None,
    categories: list[str] | None = None,
    camera_height_m: float = CAMERA_HEIGHT_M,
    min_geodesic_m: float = MIN_GEODESIC_M,
    max_geodesic_m: float = MAX_GEODESIC_M,
    ratio_threshold: float = RATIO_THRESHOLD,
    straight_keep_prob: float = STRAIGHT_KEEP_PROB,
) -> list[Episode]:
    """Draw ``n`` episodes in ``scene``; ``scene_id`` is the path written to files.

    Episode ids are ``"<scene stem>_<index>"``. Raises ValueError when the house has no goal
    category with a start in the distance range.
    """
    if n < 0:
        raise ValueError(f"number of episodes must be >= 0, got {n}")
    scene_id = scene_id or f"{scene.name}.glb"
    goals = goals or GoalIndex(scene, navgrid)
    candidates: dict[str, np.ndarray] = {}
    for cat in categories or goals.present_categories():
        reg = goals.region(cat)
        if reg is None:
            continue
        f = reg.field_m
        ok = navgrid.navigable & np.isfinite(f) & (f >= min_geodesic_m) & (f <= max_geodesic_m)
        if ok.any():
            candidates[cat] = np.argwhere(ok)
    if not candidates:
        raise ValueError(f"scene '{scene.name}': no goal category has a start {min_geodesic_m}-{max_geodesic_m} m away")
    goal_objects: dict[str, tuple[GoalObject, ...]] = {}
    stem = PurePosixPath(scene_id).stem
    out = []
    for i, cat in enumerate(category_quota(sorted(candidates, key=goal_index), n, rng)):
        reg = goals.region(cat)
        assert reg is not None
        row, col, geo, euc = _draw_start(candidates[cat], reg, rng, ratio_threshold, straight_keep_prob)
        if cat not in goal_objects:
            goal_objects[cat] = goals.goal_objects(cat, camera_height_m)
        x, y = (float(v) for v in navgrid.cell_to_world(np.array([row, col])))
        out.append(Episode(
            episode_id=f"{stem}_{i:04d}",
            scene_id=scene_id,
            start_position=(x, y, float(scene.floor_height)),
            start_heading=float(rng.uniform(-math.pi, math.pi)),
            object_category=cat,
            geodesic_distance=geo,
            euclidean_distance=euc,
            closest_goal_object_id=reg.closest_object(row, col).instance_id,
            goals=goal_objects[cat],
        ))
    return out


def _draw_start(
    cells: np.ndarray, reg: GoalRegion, rng: np.random.Generator, threshold: float, keep_prob: float
) -> tuple[int, int, float, float]:
    euclid = reg.euclidean_field()
    for _ in range(MAX_DRAWS_PER_EPISODE):
        row, col = (int(v) for v in cells[rng.integers(len(cells))])
        geo, euc = float(reg.field_m[row, col]), float(euclid[row, col])
        if euc > 0 and geo / euc >= threshold:
            break
        if rng.random() < keep_prob:
            break
    return row, col, geo, euc
