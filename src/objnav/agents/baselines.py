"""Baselines: the paper's Random agent and three long-term-goal policies for the modular agent.

- :class:`RandomAgent`: uniform over STOP / MOVE_FORWARD / TURN_LEFT / TURN_RIGHT (the
  paper's Random row; it usually STOPs within a few steps, hence its ~0 success).
- :class:`RandomGoalPolicy`: a uniformly random cell of the local window.
- :class:`FrontierPolicy`: the nearest frontier cell (explored, free, next to unexplored).
  "Nearest" is geodesic by default -- fast marching from the agent over the obstacle map
  dilated by the agent radius, so a frontier behind a wall is as far as the way round it
  -- or straight-line (``metric="euclidean"``). Frontiers closer than ``min_distance_m``
  are skipped while a farther one exists; pieces smaller than ``min_cells`` are holes,
  not frontiers; frontiers within ``visited_radius_m`` of the trajectory are ones the
  camera cannot resolve from nearby (its blind zone), so they are dropped (on 20 val
  episodes this took success from 0.50 to 0.95). No frontier (or none reachable): a
  random goal.
- :class:`OraclePolicy`: the upper bound. It reads the ground truth the env adapter put
  in ``EpisodeInfo.privileged`` (:mod:`objnav.agents.adapters`): the footprints of every
  target instance become the goal (target found from the first step, so the planner
  STOPs within the success distance of the nearest one) and the true obstacle map
  replaces the mapped one in the planner. When no target lies inside the global map
  (houses larger than the map around the start), the part of the success region inside
  it is the goal instead, without STOP (the "end" protocol still counts it).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from objnav.agents.base import Agent, EpisodeInfo, GoalDecision, LongTermGoalPolicy, PolicyContext, goal_mask_from_cell
from objnav.agents.config import (
    FRONTIER_MIN_CELLS,
    FRONTIER_MIN_DISTANCE_M,
    FRONTIER_VISITED_RADIUS_M,
)
from objnav.agents.modular import MAP_THRESHOLD
from objnav.embodiment import AGENT_RADIUS_M
from objnav.mapping.channels import EXPLORED, OBSTACLE
from objnav.mapping.config import MAP_CELL_M
from objnav.mapping.policy_maps import LOCAL_VISITED
from objnav.planning.config import DistanceMetric, PlannerConfig
from objnav.planning.fmm import dilate, dilation_radius_cells, distance_field
from objnav.planning.frontier import frontier_mask
from objnav.types import Action, Observations

EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)
GOAL_REACHED_M = PlannerConfig.goal_reached_m  # the planner's default
# Cells of unknown kept around the explored box when marching frontier distances.
FIELD_MARGIN_CELLS = 10
RANDOM_ACTIONS = (Action.STOP, Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)


class RandomAgent(Agent):
    """Uniform over the four actions, from one seeded generator (reproducible runs)."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, info: EpisodeInfo) -> None:
        """Nothing to forget; the generator continues so episodes differ."""

    def act(self, obs: Observations) -> Action:
        return RANDOM_ACTIONS[int(self.rng.integers(len(RANDOM_ACTIONS)))]


class RandomGoalPolicy(LongTermGoalPolicy):
    """A uniformly random cell of the local window at every decision."""

    name = "random-goal"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        size = ctx.local_maps.shape[-1]
        r, c = (int(v) for v in self.rng.integers(0, size, size=2))
        return GoalDecision(goal_mask=goal_mask_from_cell((r, c), (size, size)), action=np.array([r, c]))


class FrontierPolicy(LongTermGoalPolicy):
    """The nearest frontier cell of the local window (see the module docstring)."""

    name = "frontier"

    def __init__(
        self,
        seed: int = 0,
        metric: DistanceMetric | str = DistanceMetric.GEODESIC,
        min_distance_m: float = FRONTIER_MIN_DISTANCE_M,
        min_cells: int = FRONTIER_MIN_CELLS,
        visited_radius_m: float = FRONTIER_VISITED_RADIUS_M,
        cell_m: float = MAP_CELL_M,
        agent_radius_m: float = AGENT_RADIUS_M,
    ) -> None:
        self.metric = DistanceMetric(metric)
        self.min_distance_m = min_distance_m
        self.min_cells = min_cells
        self.visited_radius_m = visited_radius_m
        self.cell_m = cell_m
        self.radius = dilation_radius_cells(agent_radius_m, cell_m)
        self.fallback = RandomGoalPolicy(seed)
        self.last_reason = ""

    def frontier_cells(self, local_maps: np.ndarray) -> np.ndarray:
        """(L, L) bool frontier cells clear of the dilated obstacles, small pieces dropped."""
        obstacle = local_maps[OBSTACLE] >= MAP_THRESHOLD
        explored = local_maps[EXPLORED] >= MAP_THRESHOLD
        frontier = frontier_mask(explored, obstacle) & ~dilate(obstacle, self.radius)
        labels, n = ndimage.label(frontier, structure=EIGHT_CONNECTED)
        if n == 0:
            return frontier
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        keep = sizes >= self.min_cells
        keep[0] = False
        return keep[labels]

    def distances_m(self, local_maps: np.ndarray, agent_rc: np.ndarray) -> np.ndarray:
        """(L, L) metres from the agent to every cell under ``metric`` (inf: unreachable).

        Geodesic distances are marched only over the box of the explored cells and the
        agent (grown by a margin): frontiers lie inside it, and a detour through the
        unknown beyond it would not be shorter in any way the map can tell.
        """
        size = local_maps.shape[-1]
        r = int(np.clip(agent_rc[0], 0, size - 1))
        c = int(np.clip(agent_rc[1], 0, size - 1))
        if self.metric == DistanceMetric.EUCLIDEAN:
            rows, cols = np.mgrid[0:size, 0:size]
            return np.hypot(rows - r, cols - c) * self.cell_m
        explored = local_maps[EXPLORED] >= MAP_THRESHOLD
        rows = np.flatnonzero(explored.any(axis=1))
        cols = np.flatnonzero(explored.any(axis=0))
        pad = self.radius + FIELD_MARGIN_CELLS
        r0 = max(0, min(r, rows.min() if rows.size else r) - pad)
        r1 = min(size, max(r, rows.max() if rows.size else r) + pad + 1)
        c0 = max(0, min(c, cols.min() if cols.size else c) - pad)
        c1 = min(size, max(c, cols.max() if cols.size else c) + pad + 1)
        obstacle = local_maps[OBSTACLE, r0:r1, c0:c1] >= MAP_THRESHOLD
        free = ~dilate(obstacle, self.radius)
        # The agent may stand inside the dilation (against a wall): free its own disk.
        lr, lc = r - r0, c - c0
        k = self.radius
        lo_r, lo_c = max(0, lr - k), max(0, lc - k)
        free[lo_r : lr + k + 1, lo_c : lc + k + 1] |= ~obstacle[lo_r : lr + k + 1, lo_c : lc + k + 1]
        out = np.full((size, size), np.inf)
        out[r0:r1, c0:c1] = distance_field(free, goal_mask_from_cell((lr, lc), free.shape), self.cell_m)
        return out

    def unvisited(self, ctx: PolicyContext) -> np.ndarray:
        """(L, L) bool: cells farther than ``visited_radius_m`` from the trajectory so far.

        The camera does not see the floor within ~1.4 m of the agent (0.88 m high, 31.7 deg
        half vertical FOV), so the unknown cells next to a frontier the agent stood on stay
        unknown: without this it would shuttle between two such frontiers forever.
        """
        visited = ctx.policy_input[0, LOCAL_VISITED].cpu().numpy() >= MAP_THRESHOLD
        if not visited.any() or self.visited_radius_m <= 0:
            return np.ones(visited.shape, dtype=bool)
        return ndimage.distance_transform_edt(~visited) * self.cell_m > self.visited_radius_m

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        frontier = self.frontier_cells(ctx.local_maps) & self.unvisited(ctx)
        dist = self.distances_m(ctx.local_maps, ctx.agent_local_rc)
        reachable = frontier & np.isfinite(dist)
        if not reachable.any():
            self.last_reason = "random: no reachable frontier"
            return self.fallback.decide(ctx)
        far = reachable & (dist >= self.min_distance_m)
        pool = far if far.any() else reachable
        masked = np.where(pool, dist, np.inf)
        r, c = np.unravel_index(int(np.argmin(masked)), masked.shape)
        self.last_reason = "frontier"
        size = ctx.local_maps.shape[-1]
        return GoalDecision(goal_mask=goal_mask_from_cell((int(r), int(c)), (size, size)), action=np.array([r, c]))


class OraclePolicy(LongTermGoalPolicy):
    """Goes to the true target cells over the true obstacle map (needs privileged info)."""

    name = "oracle"
    needs_privileged = True

    def __init__(self, goal_reached_m: float = GOAL_REACHED_M, cell_m: float = MAP_CELL_M) -> None:
        self.core_cells = goal_reached_m / cell_m

    def _region_core(self, region: np.ndarray) -> np.ndarray:
        """Every target lies beyond the global map (a house larger than the map around the
        start): wait in the success region the map holds, far enough inside it that the
        planner's "goal reached" (within goal_reached_m) is inside too."""
        if not region.any():
            return region
        core = ndimage.distance_transform_edt(region) > self.core_cells
        return core if core.any() else region

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        priv = ctx.privileged
        if priv is None:
            raise ValueError(
                "OraclePolicy: no privileged info; reset the agent with "
                "objnav.agents.adapters.episode_info(env, cfg.mapping, privileged=True)"
            )
        target = np.asarray(priv.target, dtype=bool)
        found = bool(target.any())
        if not found:
            target = self._region_core(np.asarray(priv.success_region, dtype=bool))
        size = ctx.local_maps.shape[-1]
        r0, c0 = (int(v) for v in ctx.local_origin_rc)
        return GoalDecision(
            goal_mask=target[r0 : r0 + size, c0 : c0 + size].copy(),
            target_found=found,
            global_goal_mask=target,
            planner_obstacle=np.asarray(priv.obstacle, dtype=bool),
        )
