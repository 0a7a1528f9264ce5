"""The Fast Marching local policy: goal cells + obstacle map + pose -> one action.

Each call: record a collision if the last MOVE_FORWARD was blocked; compute (or re-use) the
distance field to the goal over the dilated obstacle map on a window; pick the short-term
goal, the cell within one forward step with the lowest distance that the agent can see in
a straight line; turn towards it if it is more than half a turn off the heading, else move
forward; STOP within the success distance of a target. When the goal is unreachable the
fallbacks run in a fixed order, each named in ``PlanResult.attempts``:

    "goal" -> "full_map" -> "clear_collisions" -> "dilation_<k>" (k = r-1 ... min)
    -> "frontier" -> "frontier_dilation_<min>" -> "nothing_left" (STOP)

Coordinates are the map's cells ([row, col], col along +x, row along +y, continuous
positions in cell units with cell (i, j) spanning [i, i+1) x [j, j+1)); heading is CCW
from +x. They must stay in one fixed map frame for the episode (the global map); call
:meth:`FMMPlanner.reset` when it moves.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from objnav.mapping.config import MAP_CELL_M
from objnav.planning.collision import CollisionMap
from objnav.planning.config import PlannerConfig
from objnav.planning.fmm import (
    CachedField,
    DilationCache,
    Window,
    bounding_box,
    dilate,
    dilation_radius_cells,
    distance_field,
    field_still_valid,
    full_window,
    window_around,
)
from objnav.planning.frontier import frontier_mask
from objnav.task.config import FORWARD_STEP_M, TURN_ANGLE_DEG
from objnav.types import Action

# Samples per cell along a short-term goal's line of sight.
LOS_SAMPLES_PER_CELL = 2
# Below this many cells the short-term goal is the agent's own spot: no direction to take.
MIN_STEER_CELLS = 0.5


@dataclass(frozen=True)
class PlanResult:
    """What the planner decided and why.

    ``reachable``: the requested goal was reached by a plan (possibly after clearing
    collisions or shrinking the dilation); ``distance_to_goal_m`` is the geodesic distance
    to it (+inf when not reachable). ``reason`` names the stage that produced the action:
    ``target_reached`` (STOP), ``goal_reached`` (a non-target goal within goal_reached_m:
    the agent turns in place, pick a new goal), or the last of ``attempts``.
    """

    action: Action
    short_term_goal_rc: tuple[int, int] | None
    reachable: bool
    reason: str
    distance_to_goal_m: float
    goal_reached: bool = False
    attempts: tuple[str, ...] = ()
    collision: bool = False  # this call recorded a blocked move
    fmm_runs: int = 0  # fast-marching runs this call cost


@dataclass
class _Outcome:
    """One stage's plan: its best short-term goal and the agent's distance (inf: none)."""

    distance_m: float
    stg_rc: tuple[int, int] | None
    window: Window = field(default_factory=lambda: Window(0, 0, 0, 0))

    @property
    def reachable(self) -> bool:
        return math.isfinite(self.distance_m)


class FMMPlanner:
    """Fast Marching local policy with a collision map, field re-use and fallbacks."""

    def __init__(
        self,
        cfg: PlannerConfig,
        cell_m: float = MAP_CELL_M,
        forward_step_m: float = FORWARD_STEP_M,
        turn_angle_deg: float = TURN_ANGLE_DEG,
    ) -> None:
        cfg.validate()
        if cell_m <= 0 or forward_step_m <= 0 or turn_angle_deg <= 0:
            raise ValueError("FMMPlanner: cell_m, forward_step_m and turn_angle_deg must be positive")
        self.cfg = cfg
        self.cell_m = cell_m
        self.forward_step_m = forward_step_m
        self.half_turn = math.radians(turn_angle_deg) / 2.0
        self.radius = dilation_radius_cells(cfg.agent_radius_m, cell_m)
        self.reach_cells = forward_step_m / cell_m
        self.stats = {"fmm_runs": 0, "reused": 0, "stale_reused": 0}
        self.collisions: CollisionMap | None = None
        self.reset()

    def reset(self) -> None:
        """New episode: forget collisions, cached fields and the previous pose."""
        self.collisions = None
        self._dilations: dict[int, DilationCache] = {}
        self._fields: dict[tuple[str, int], CachedField] = {}
        self._prev: tuple[np.ndarray, float, Action] | None = None

    # ------------------------------------------------------------------ public API
    def plan(
        self,
        obstacle: np.ndarray,
        goal_mask: np.ndarray,
        agent_rc: tuple[float, float] | np.ndarray,
        heading: float,
        stop_when_reached: bool,
        explored: np.ndarray | None = None,
        last_action: Action | None = None,
    ) -> PlanResult:
        """Decide the next action towards ``goal_mask``.

        ``obstacle``, ``goal_mask``, ``explored``: (H, W) bool maps. ``explored`` enables the
        frontier fallback. ``last_action``: the action executed since the previous call
        (default: the one this planner returned), used to detect a blocked move.
        """
        obstacle = np.asarray(obstacle, dtype=bool)
        goal = np.asarray(goal_mask, dtype=bool)
        agent = np.asarray(agent_rc, dtype=float).reshape(2)
        self._check_inputs(obstacle, goal, agent, explored)
        collided = self._record_collision(agent, last_action)
        runs_before = self.stats["fmm_runs"]
        result = self._decide(obstacle, goal, agent, heading, stop_when_reached, explored)
        result = dataclasses.replace(result, collision=collided, fmm_runs=self.stats["fmm_runs"] - runs_before)
        self._prev = (agent.copy(), float(heading), result.action)
        return result

    # ------------------------------------------------------------------ decision
    def _decide(
        self,
        obstacle: np.ndarray,
        goal: np.ndarray,
        agent: np.ndarray,
        heading: float,
        stop_when_reached: bool,
        explored: np.ndarray | None,
    ) -> PlanResult:
        cfg = self.cfg
        stop_m = cfg.success_distance_m - cfg.stop_margin_m
        attempts: list[str] = []
        has_goal = bool(goal.any())
        if has_goal and stop_when_reached and cfg.stop_metric == "euclidean":
            euclid = self._euclidean_distance_m(goal, agent)
            if euclid <= stop_m:
                return PlanResult(Action.STOP, None, True, "target_reached", euclid, goal_reached=True)
        outcome = _Outcome(math.inf, None)
        if has_goal:
            outcome = self._goal_stages(obstacle, goal, agent, attempts)
        if outcome.reachable:
            reached_m = stop_m if stop_when_reached else cfg.goal_reached_m
            if outcome.distance_m <= reached_m:
                if stop_when_reached:
                    return PlanResult(
                        Action.STOP, outcome.stg_rc, True, "target_reached", outcome.distance_m,
                        goal_reached=True, attempts=tuple(attempts),
                    )
                return PlanResult(
                    Action.TURN_LEFT, outcome.stg_rc, True, "goal_reached", outcome.distance_m,
                    goal_reached=True, attempts=tuple(attempts),
                )
            action = self._steer(outcome.stg_rc, agent, heading)
            return PlanResult(action, outcome.stg_rc, True, attempts[-1], outcome.distance_m, attempts=tuple(attempts))
        goal_distance = math.inf
        if explored is not None:
            frontier = self._frontier_stages(obstacle, np.asarray(explored, dtype=bool), agent, attempts)
            if frontier.reachable:
                if frontier.distance_m <= cfg.goal_reached_m:
                    action = Action.TURN_LEFT  # at the frontier: look into the unknown
                else:
                    action = self._steer(frontier.stg_rc, agent, heading)
                return PlanResult(action, frontier.stg_rc, False, attempts[-1], goal_distance, attempts=tuple(attempts))
        attempts.append("nothing_left")
        return PlanResult(Action.STOP, None, False, "nothing_left", goal_distance, attempts=tuple(attempts))

    def _goal_stages(
        self, obstacle: np.ndarray, goal: np.ndarray, agent: np.ndarray, attempts: list[str]
    ) -> _Outcome:
        """Plan to the goal, then the fallbacks that still aim at it (in order)."""
        attempts.append("goal")
        outcome = self._stage("goal", obstacle, goal, agent, self.radius, True)
        if outcome.reachable:
            return outcome
        if self._retry_full(outcome):
            attempts.append("full_map")
            outcome = self._stage("goal", obstacle, goal, agent, self.radius, True, force_full=True)
            if outcome.reachable:
                return outcome
        full = self.cfg.full_map_before_fallback
        assert self.collisions is not None
        if self.collisions.mask.any():
            attempts.append("clear_collisions")
            self.collisions.clear()
            outcome = self._stage("goal", obstacle, goal, agent, self.radius, True, force_full=full)
            if outcome.reachable:
                return outcome
        for radius in range(self.radius - 1, self.cfg.min_dilation_cells - 1, -1):
            attempts.append(f"dilation_{radius}")
            outcome = self._stage("goal", obstacle, goal, agent, radius, True, force_full=full)
            if outcome.reachable:
                return outcome
        return outcome

    def _frontier_stages(
        self, obstacle: np.ndarray, explored: np.ndarray, agent: np.ndarray, attempts: list[str]
    ) -> _Outcome:
        """Nearest frontier at the full dilation, then at the smallest one."""
        frontier = frontier_mask(explored, obstacle)
        outcome = _Outcome(math.inf, None)
        radii = [self.radius] + ([self.cfg.min_dilation_cells] if self.cfg.min_dilation_cells < self.radius else [])
        for radius in radii:
            attempts.append("frontier" if radius == self.radius else f"frontier_dilation_{radius}")
            reachable_frontier = frontier & ~self._dilated(obstacle, radius)
            if not reachable_frontier.any():
                continue
            outcome = self._stage("frontier", obstacle, reachable_frontier, agent, radius, False)
            if outcome.reachable:
                return outcome
        return outcome

    def _retry_full(self, outcome: _Outcome) -> bool:
        return self.cfg.full_map_before_fallback and self.cfg.use_window and outcome.window != full_window(
            self._shape
        )

    # ------------------------------------------------------------------ one stage
    def _stage(
        self,
        kind: str,
        obstacle: np.ndarray,
        goal: np.ndarray,
        agent: np.ndarray,
        radius: int,
        goal_band: bool,
        force_full: bool = False,
    ) -> _Outcome:
        """Field to ``goal`` at dilation ``radius`` (re-used when safe), then the best next cell."""
        assert self.collisions is not None
        key = (kind, radius)
        cached = self._fields.get(key)
        same_goal = cached is not None and np.array_equal(cached.goal, goal)
        window = self._choose_window(cached if same_goal else None, goal, agent, force_full)
        sl = window.slices
        blocked = self._dilated(obstacle, radius)[sl].copy()
        collision_w = self.collisions.mask[sl]
        blocked |= collision_w
        goal_w = goal[sl]
        band_w = self._goal_band(goal, radius, window) if goal_band else goal_w
        traversable = ~blocked | band_w
        local = agent - np.array([window.r0, window.c0], dtype=float)
        cand = self._disk_cells(local, window.shape)
        if cached is not None and same_goal and cached.window == window and self._may_reuse(
            cached, traversable, collision_w, cand, local
        ):
            cached.age += 1
            fmm = cached.field
        else:
            fmm = distance_field(traversable, goal_w, self.cell_m, self.cfg.fmm_order)
            self.stats["fmm_runs"] += 1
            self._fields[key] = CachedField(
                window=window, goal=goal.copy(), traversable=traversable, collision=collision_w.copy(),
                field=fmm, cell_m=self.cell_m,
            )
        los = traversable
        ar, ac = int(local[0]), int(local[1])
        if not traversable[ar, ac]:
            # Inside the dilated obstacles (pushed against a wall): see past the dilation.
            raw_w = obstacle[sl] | collision_w
            los = ~raw_w | band_w
        return self._best_cell(fmm, los, cand, local, window)

    def _may_reuse(
        self, cached: CachedField, traversable: np.ndarray, collision_w: np.ndarray, cand: np.ndarray, local: np.ndarray
    ) -> bool:
        cfg = self.cfg
        if not cfg.reuse_field:
            return False
        if field_still_valid(cached, traversable, cand, local, self.reach_cells, cfg.reuse_tolerance_cells):
            self.stats["reused"] += 1
            return True
        unchanged_collisions = np.array_equal(cached.collision, collision_w)
        no_removal = not np.any(traversable & ~cached.traversable)
        if cfg.stale_reuse_steps > 0 and cached.stale < cfg.stale_reuse_steps and unchanged_collisions and no_removal:
            cached.stale += 1
            self.stats["stale_reused"] += 1
            return True
        return False

    def _choose_window(self, cached: CachedField | None, goal: np.ndarray, agent: np.ndarray, force_full: bool) -> Window:
        full = full_window(self._shape)
        if force_full or not self.cfg.use_window:
            return full
        box = bounding_box(goal)
        keep = self.cfg.window_keep_inside_m / self.cell_m
        if cached is not None and (box is None or cached.window.contains_box(box)):
            if self._well_inside(cached.window, agent, keep):
                return cached.window
        return window_around(self._shape, box, agent, int(math.ceil(self.cfg.window_margin_m / self.cell_m)))

    def _well_inside(self, window: Window, agent: np.ndarray, margin: float) -> bool:
        """Agent at least ``margin`` cells from every window side that is not the map's edge."""
        r, c = float(agent[0]), float(agent[1])
        height, width = self._shape
        return (
            (window.r0 == 0 or r >= window.r0 + margin)
            and (window.r1 == height or r <= window.r1 - margin)
            and (window.c0 == 0 or c >= window.c0 + margin)
            and (window.c1 == width or c <= window.c1 - margin)
            and window.contains(agent)
        )

    def _best_cell(
        self, fmm: np.ndarray, los: np.ndarray, cand: np.ndarray, local: np.ndarray, window: Window
    ) -> _Outcome:
        """Lowest-distance candidate in straight-line sight; the agent's distance through it."""
        if len(cand) == 0:
            return _Outcome(math.inf, None, window)
        values = fmm[cand[:, 0], cand[:, 1]]
        ok = np.isfinite(values)
        if not ok.any():
            return _Outcome(math.inf, None, window)
        cand, values = cand[ok], values[ok]
        centres = cand + 0.5
        offsets = centres - local
        steps = int(math.ceil(self.reach_cells * LOS_SAMPLES_PER_CELL)) + 2
        t = np.linspace(0.0, 1.0, steps)
        points = np.floor(local[None, None, :] + t[None, :, None] * offsets[:, None, :]).astype(int)
        visible = los[points[..., 0], points[..., 1]].all(axis=1)
        if not visible.any():
            return _Outcome(math.inf, None, window)
        cand, values, offsets = cand[visible], values[visible], offsets[visible]
        gap_m = np.hypot(offsets[:, 0], offsets[:, 1]) * self.cell_m
        distance = float(np.min(values + gap_m))
        best = int(np.lexsort((gap_m, values))[0])
        stg = (int(cand[best, 0]) + window.r0, int(cand[best, 1]) + window.c0)
        return _Outcome(distance, stg, window)

    # ------------------------------------------------------------------ helpers
    def _steer(self, stg_rc: tuple[int, int] | None, agent: np.ndarray, heading: float) -> Action:
        """Turn towards the short-term goal if it is more than half a turn off, else go."""
        if stg_rc is None:
            return Action.TURN_LEFT
        d_row = stg_rc[0] + 0.5 - agent[0]
        d_col = stg_rc[1] + 0.5 - agent[1]
        if math.hypot(d_row, d_col) < MIN_STEER_CELLS:
            return Action.TURN_LEFT
        relative = math.remainder(math.atan2(d_row, d_col) - heading, 2.0 * math.pi)
        if relative > self.half_turn:
            return Action.TURN_LEFT
        if relative < -self.half_turn:
            return Action.TURN_RIGHT
        return Action.MOVE_FORWARD

    def _disk_cells(self, local: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """(N, 2) window cells whose centres are within one forward step of the agent."""
        reach = self.reach_cells
        r_lo, r_hi = max(0, int(math.floor(local[0] - reach))), min(shape[0], int(math.floor(local[0] + reach)) + 1)
        c_lo, c_hi = max(0, int(math.floor(local[1] - reach))), min(shape[1], int(math.floor(local[1] + reach)) + 1)
        rows, cols = np.mgrid[r_lo:r_hi, c_lo:c_hi]
        inside = np.hypot(rows + 0.5 - local[0], cols + 0.5 - local[1]) <= reach + 1e-9
        return np.stack([rows[inside], cols[inside]], axis=1)

    def _dilated(self, obstacle: np.ndarray, radius: int) -> np.ndarray:
        cache = self._dilations.get(radius)
        if cache is None:
            cache = self._dilations[radius] = DilationCache(radius)
        return cache.get(obstacle)

    def _goal_band(self, goal: np.ndarray, radius: int, window: Window) -> np.ndarray:
        """Goal cells and cells within ``radius`` of them, on the window.

        A target is itself an obstacle, so its dilation would wall it off; the band lets
        the field reach the goal cells (the agent STOPs well before entering it).
        """
        out = np.zeros(window.shape, dtype=bool)
        box = bounding_box(goal[window.slices])
        if box is None:
            return out
        pad = radius
        r0, r1 = max(0, box.r0 - pad), min(window.shape[0], box.r1 + pad)
        c0, c1 = max(0, box.c0 - pad), min(window.shape[1], box.c1 + pad)
        out[r0:r1, c0:c1] = dilate(goal[window.slices][r0:r1, c0:c1], radius)
        return out

    def _euclidean_distance_m(self, goal: np.ndarray, agent: np.ndarray) -> float:
        rows, cols = np.nonzero(goal)
        return float(np.min(np.hypot(rows + 0.5 - agent[0], cols + 0.5 - agent[1]))) * self.cell_m

    def _record_collision(self, agent: np.ndarray, last_action: Action | None) -> bool:
        assert self.collisions is not None
        if self._prev is None:
            return False
        prev_rc, prev_heading, own_action = self._prev
        action = own_action if last_action is None else last_action
        return self.collisions.update(prev_rc, agent, prev_heading, action, self.forward_step_m)

    def _check_inputs(
        self, obstacle: np.ndarray, goal: np.ndarray, agent: np.ndarray, explored: np.ndarray | None
    ) -> None:
        if obstacle.ndim != 2:
            raise ValueError(f"FMMPlanner.plan: obstacle must be (H, W), got shape {obstacle.shape}")
        if goal.shape != obstacle.shape or (explored is not None and np.shape(explored) != obstacle.shape):
            raise ValueError(
                f"FMMPlanner.plan: goal_mask {goal.shape} / explored {np.shape(explored)} must match obstacle {obstacle.shape}"
            )
        if not (0 <= agent[0] < obstacle.shape[0] and 0 <= agent[1] < obstacle.shape[1]):
            raise ValueError(f"FMMPlanner.plan: agent_rc {tuple(agent)} outside the map {obstacle.shape}")
        if self.collisions is None or self.collisions.shape != obstacle.shape:
            cfg = self.cfg
            self.collisions = CollisionMap(
                obstacle.shape, self.cell_m, offset_m=cfg.agent_radius_m, depth_m=cfg.collision_depth_m,
                width_m=cfg.collision_width_m, min_fraction=cfg.collision_min_fraction,
            )
            self._fields.clear()
            self._dilations.clear()

    @property
    def _shape(self) -> tuple[int, int]:
        assert self.collisions is not None
        return self.collisions.shape
