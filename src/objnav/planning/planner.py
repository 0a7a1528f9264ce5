"""The Fast Marching local policy: goal cells + obstacle map + pose -> one action.

Each call: record a collision if the last MOVE_FORWARD was blocked; compute (or re-use) the
distance field to the goal over the dilated obstacle map on a window; pick the short-term
goal, the cell within one forward step with the lowest distance that the agent can see in
a straight line; turn towards it if it is more than half a turn off the heading, else move
forward (or, with ``steering="lookahead"``, pick among the headings the turns can reach);
STOP within the success distance of a target. When the goal is unreachable the fallbacks
run in a fixed order, each named in ``PlanResult.attempts``:

    "goal"              the window round agent and goal
    "full_map"          the same on the whole map (when the window was smaller)
    "clear_collisions"  without the collision map; the map is cleared only if that opens
                        the way (else it stays: the smaller dilations keep its evidence)
    "dilation_<k>"      obstacle dilation shrunk one cell at a time, k = r-1 ... min
    "frontier"          the nearest frontier cell (needs ``explored``), then at the
    "frontier_dilation_<min>"  smallest dilation
    "nothing_left"      STOP

Coordinates are the map's cells ([row, col], col along +x, row along +y, continuous
positions in cell units with cell (i, j) spanning [i, i+1) x [j, j+1), as
:mod:`objnav.mapping.state` defines them); heading is CCW from +x. They must stay in one
fixed map frame for the episode (the global map); call :meth:`FMMPlanner.reset` when it
moves and at every new episode.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np

from objnav.embodiment import Embodiment
from objnav.mapping.config import MAP_CELL_M
from objnav.planning.collision import CollisionMap
from objnav.planning.config import DistanceMetric, PlannerConfig, Steering
from objnav.planning.fields import (
    WHOLE_MAP,
    WHOLE_OR_DETOUR,
    WINDOW,
    FieldPlanner,
    FieldScope,
    StageKind,
    StageOutcome,
    lookahead_turns,
)
from objnav.planning.fmm import dilation_radius_cells, full_window
from objnav.planning.frontier import frontier_mask
from objnav.types import Action

# Below this many cells the short-term goal is the agent's own spot: no direction to take.
MIN_STEER_CELLS = 0.5


class PlanReason(str, enum.Enum):
    """Why the planner chose its action: an outcome, or the stage (module docstring) that planned it."""

    TARGET_REACHED = "target_reached"  # STOP within the success distance of a target
    GOAL_REACHED = "goal_reached"  # a non-target goal within goal_reached_m: turn, decide anew
    GOAL = "goal"
    FULL_MAP = "full_map"
    CLEAR_COLLISIONS = "clear_collisions"
    DILATION = "dilation"
    FRONTIER = "frontier"
    FRONTIER_DILATION = "frontier_dilation"
    NOTHING_LEFT = "nothing_left"


@dataclass(frozen=True)
class PlanAttempt:
    """One stage the planner tried; the shrinking-dilation stages say at which radius."""

    stage: PlanReason
    dilation_cells: int | None = None

    @property
    def label(self) -> str:
        """``"goal"``, ``"dilation_3"``, ... (as the module docstring names the stages)."""
        return self.stage.value if self.dilation_cells is None else f"{self.stage.value}_{self.dilation_cells}"


@dataclass(frozen=True)
class PlanResult:
    """What the planner decided and why.

    ``reachable``: the requested goal was reached by a plan (possibly after clearing
    collisions or shrinking the dilation); ``distance_to_goal_m`` is the geodesic distance
    to it (+inf when not reachable). ``reason``: :attr:`PlanReason.TARGET_REACHED` (STOP),
    :attr:`PlanReason.GOAL_REACHED` (a non-target goal within goal_reached_m: the agent
    turns in place, pick a new goal), or the stage of the last of ``attempts``.
    """

    action: Action
    short_term_goal_rc: tuple[int, int] | None
    reachable: bool
    reason: PlanReason
    distance_to_goal_m: float
    goal_reached: bool = False
    attempts: tuple[PlanAttempt, ...] = ()
    collision: bool = False  # this call recorded a blocked move
    fmm_runs: int = 0  # fast-marching runs this call cost
    window: tuple[int, int, int, int] | None = None  # (r0, r1, c0, c1) of the deciding field

    @property
    def attempt_labels(self) -> tuple[str, ...]:
        return tuple(a.label for a in self.attempts)


class FMMPlanner:
    """Fast Marching local policy with a collision map, field re-use and fallbacks."""

    def __init__(
        self,
        cfg: PlannerConfig,
        cell_m: float = MAP_CELL_M,
        body: Embodiment | None = None,
    ) -> None:
        """``cell_m``: the map's cells; ``body``: radius, step, turn and success distance."""
        cfg.validate()
        body = body or Embodiment()
        body.validate()
        if cell_m <= 0:
            raise ValueError("FMMPlanner: cell_m must be positive")
        if cfg.stop_margin_m >= body.success_distance_m:
            raise ValueError(f"planner.stop_margin_m ({cfg.stop_margin_m}) must be below "
                             f"embodiment.success_distance_m ({body.success_distance_m})")
        self.cfg = cfg
        self.body = body
        self.cell_m = cell_m
        self.forward_step_m = body.forward_step_m
        self.turn_rad = math.radians(body.turn_angle_deg)
        self.half_turn = self.turn_rad / 2.0
        self.radius = dilation_radius_cells(body.agent_radius_m, cell_m)
        self.fields = FieldPlanner(cfg, cell_m, reach_cells=body.forward_step_m / cell_m)
        self.collisions: CollisionMap | None = None
        self._prev: tuple[np.ndarray, float, Action] | None = None

    @property
    def stats(self) -> dict[str, int]:
        """Counters over the planner's life: fmm_runs, reused, stale_reused, prechecked_unreachable."""
        return self.fields.stats

    def reset(self) -> None:
        """New episode: forget collisions, cached fields and the previous pose."""
        self.collisions = None
        self._prev = None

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
        stop_m = self.body.success_distance_m - cfg.stop_margin_m
        attempts: list[PlanAttempt] = []
        has_goal = bool(goal.any())
        if has_goal and stop_when_reached and cfg.stop_metric == DistanceMetric.EUCLIDEAN:
            euclid = self._euclidean_distance_m(goal, agent)
            if euclid <= stop_m:
                return PlanResult(Action.STOP, None, True, PlanReason.TARGET_REACHED, euclid, goal_reached=True)
        if has_goal:
            outcome = self._goal_stages(obstacle, goal, agent, attempts)
            if outcome.reachable:
                return self._towards_goal(outcome, agent, heading, stop_when_reached, stop_m, attempts)
        if explored is not None:
            frontier = self._frontier_stages(obstacle, np.asarray(explored, dtype=bool), agent, attempts)
            if frontier.reachable:
                if frontier.distance_m <= cfg.goal_reached_m:
                    action = Action.TURN_LEFT  # at the frontier: look into the unknown
                else:
                    action = self._steer(frontier, agent, heading)
                return PlanResult(
                    action, frontier.stg_rc, False, attempts[-1].stage, math.inf,
                    attempts=tuple(attempts), window=_box(frontier),
                )
        attempts.append(PlanAttempt(PlanReason.NOTHING_LEFT))
        return PlanResult(Action.STOP, None, False, PlanReason.NOTHING_LEFT, math.inf, attempts=tuple(attempts))

    def _towards_goal(
        self, outcome: StageOutcome, agent: np.ndarray, heading: float, stop_when_reached: bool,
        stop_m: float, attempts: list[PlanAttempt],
    ) -> PlanResult:
        """STOP at a target, turn in place at a reached long-term goal, else steer."""
        common = dict(attempts=tuple(attempts), window=_box(outcome))
        if stop_when_reached and outcome.distance_m <= stop_m:
            return PlanResult(
                Action.STOP, outcome.stg_rc, True, PlanReason.TARGET_REACHED, outcome.distance_m, goal_reached=True, **common
            )
        if not stop_when_reached and outcome.distance_m <= self.cfg.goal_reached_m:
            return PlanResult(
                Action.TURN_LEFT, outcome.stg_rc, True, PlanReason.GOAL_REACHED, outcome.distance_m, goal_reached=True, **common
            )
        action = self._steer(outcome, agent, heading)
        return PlanResult(action, outcome.stg_rc, True, attempts[-1].stage, outcome.distance_m, **common)

    def _goal_stages(
        self, obstacle: np.ndarray, goal: np.ndarray, agent: np.ndarray, attempts: list[PlanAttempt]
    ) -> StageOutcome:
        """Plan to the goal, then the fallbacks that still aim at it (in order)."""
        assert self.collisions is not None
        cfg = self.cfg

        fallback_where = WHOLE_OR_DETOUR if cfg.full_map_before_fallback else WINDOW

        def stage(
            radius: int, where: FieldScope = fallback_where, precheck: bool = True, collision: np.ndarray | None = None
        ) -> StageOutcome:
            return self.fields.stage(
                StageKind.GOAL, obstacle, self.collisions.mask if collision is None else collision, goal, agent, radius,
                goal_band=True, where=where, precheck=precheck,
            )

        attempts.append(PlanAttempt(PlanReason.GOAL))
        outcome = stage(self.radius, where=WINDOW, precheck=False)
        if outcome.reachable:
            return outcome
        full_map = full_window(self._shape)
        if cfg.full_map_before_fallback and outcome.window != full_map:
            attempts.append(PlanAttempt(PlanReason.FULL_MAP))
            outcome = stage(self.radius, where=WHOLE_MAP)
            if outcome.reachable:
                return outcome
        if self.collisions.mask.any():
            # Cleared only if that opens the way: collisions are evidence, and the smaller
            # dilations below keep them, or the agent would bump into the same too-narrow gap
            # again and again (measured: most collisions of the benchmark, without this).
            attempts.append(PlanAttempt(PlanReason.CLEAR_COLLISIONS))
            no_collisions = np.zeros_like(self.collisions.mask)
            outcome = stage(self.radius, collision=no_collisions)
            if outcome.reachable:
                self.collisions.clear()
                return outcome
        for radius in range(self.radius - 1, cfg.min_dilation_cells - 1, -1):
            attempts.append(PlanAttempt(PlanReason.DILATION, radius))
            outcome = stage(radius)
            if outcome.reachable:
                return outcome
        return outcome

    def _frontier_stages(
        self, obstacle: np.ndarray, explored: np.ndarray, agent: np.ndarray, attempts: list[PlanAttempt]
    ) -> StageOutcome:
        """Nearest frontier at the full dilation, then at the smallest one."""
        assert self.collisions is not None
        frontier = frontier_mask(explored, obstacle)
        outcome = StageOutcome(math.inf, None, full_window(self._shape))
        radii = [self.radius] + ([self.cfg.min_dilation_cells] if self.cfg.min_dilation_cells < self.radius else [])
        for radius in radii:
            attempts.append(PlanAttempt(PlanReason.FRONTIER) if radius == self.radius
                            else PlanAttempt(PlanReason.FRONTIER_DILATION, radius))
            reachable_frontier = frontier & ~self.fields.dilated(obstacle, radius)
            if not reachable_frontier.any():
                continue
            outcome = self.fields.stage(
                StageKind.FRONTIER, obstacle, self.collisions.mask, reachable_frontier, agent, radius,
                goal_band=False, precheck=True,
            )
            if outcome.reachable:
                return outcome
        return outcome

    # ------------------------------------------------------------------ helpers
    def _steer(self, outcome: StageOutcome, agent: np.ndarray, heading: float) -> Action:
        """The action towards the short-term goal (see ``PlannerConfig.steering``)."""
        if self.cfg.steering == Steering.LOOKAHEAD:
            turns = lookahead_turns(
                outcome, agent, heading, self.turn_rad, self.fields.reach_cells, self.cfg.turn_cost_m
            )
            if turns is not None:
                return Action.MOVE_FORWARD if turns == 0 else (Action.TURN_LEFT if turns > 0 else Action.TURN_RIGHT)
        return self._steer_angle(outcome.stg_rc, agent, heading)

    def _steer_angle(self, stg_rc: tuple[int, int] | None, agent: np.ndarray, heading: float) -> Action:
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
                obstacle.shape, self.cell_m, offset_m=self.body.agent_radius_m, depth_m=cfg.collision_depth_m,
                width_m=self.body.agent_radius_m * 2 if cfg.collision_width_m is None else cfg.collision_width_m,
                min_fraction=cfg.collision_min_fraction,
            )
            self.fields.reset(obstacle.shape)
        elif self.fields.shape != obstacle.shape:
            self.fields.reset(obstacle.shape)

    @property
    def _shape(self) -> tuple[int, int]:
        assert self.collisions is not None
        return self.collisions.shape


def _box(outcome: StageOutcome) -> tuple[int, int, int, int]:
    w = outcome.window
    return (w.r0, w.r1, w.c0, w.c1)
