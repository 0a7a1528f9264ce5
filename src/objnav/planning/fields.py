"""One planning stage: the distance field to a goal on a window, re-used when safe, and the
best next cell the agent can take from it.

Kept apart from the decision logic (:mod:`objnav.planning.planner`): this is where the
cost is, so this is where windows, cached dilations, cached fields and the cheap
reachability pre-check live.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from objnav.planning.config import PlannerConfig
from objnav.planning.fmm import (
    CachedField,
    DilationCache,
    Window,
    bounding_box,
    descent_box,
    dilate,
    distance_field,
    field_still_valid,
    full_window,
    window_around,
)

# Samples per cell along a short-term goal's line of sight.
LOS_SAMPLES_PER_CELL = 2
# Where a stage may march: a window round agent and goal; the whole map; or the whole map
# unless an earlier whole-map field of the stage left a detour window (retried whole if that
# window no longer holds a way).
class FieldScope(str, enum.Enum):
    """Where a stage marches its field (see above)."""

    WINDOW = "window"
    WHOLE_MAP = "whole"
    WHOLE_OR_DETOUR = "whole_or_detour"


WINDOW, WHOLE_MAP, WHOLE_OR_DETOUR = FieldScope.WINDOW, FieldScope.WHOLE_MAP, FieldScope.WHOLE_OR_DETOUR


class StageKind(str, enum.Enum):
    """What a stage plans to; each kind keeps its own cached fields."""

    GOAL = "goal"
    FRONTIER = "frontier"


@dataclass
class StageOutcome:
    """A stage's best short-term goal (map cell) and the agent's distance (inf: unreachable)."""

    distance_m: float
    stg_rc: tuple[int, int] | None
    window: Window
    field: np.ndarray | None = None  # the window's distance field (metres)
    los: np.ndarray | None = None  # the window cells a straight move may cross

    @property
    def reachable(self) -> bool:
        return math.isfinite(self.distance_m)


class FieldPlanner:
    """Distance fields per (stage kind, dilation radius), with windows and re-use."""

    def __init__(self, cfg: PlannerConfig, cell_m: float, reach_cells: float) -> None:
        self.cfg = cfg
        self.cell_m = cell_m
        self.reach_cells = reach_cells
        self.stats = {"fmm_runs": 0, "reused": 0, "stale_reused": 0, "prechecked_unreachable": 0}
        self.shape: tuple[int, int] = (0, 0)
        self._dilations: dict[int, DilationCache] = {}
        self._fields: dict[tuple[str, int], CachedField] = {}

    def reset(self, shape: tuple[int, int]) -> None:
        """Forget every cached field and dilation (new episode or new map size)."""
        self.shape = shape
        self._dilations.clear()
        self._fields.clear()

    def dilated(self, obstacle: np.ndarray, radius: int) -> np.ndarray:
        """``obstacle`` dilated by ``radius`` cells, updated incrementally (do not modify)."""
        cache = self._dilations.get(radius)
        if cache is None:
            cache = self._dilations[radius] = DilationCache(radius)
        return cache.get(obstacle)

    def stage(
        self,
        kind: StageKind,
        obstacle: np.ndarray,
        collision: np.ndarray,
        goal: np.ndarray,
        agent: np.ndarray,
        radius: int,
        goal_band: bool,
        where: FieldScope = WINDOW,
        precheck: bool = False,
    ) -> StageOutcome:
        """Field to ``goal`` at dilation ``radius`` (re-used when safe), then the best next cell.

        ``goal_band`` lets the field into the dilation around the goal cells (a target is an
        obstacle itself). ``where``: WINDOW, WHOLE_MAP or WHOLE_OR_DETOUR. ``precheck`` first
        asks a connected-component labelling whether the agent can reach the goal at all, so
        a hopeless fallback does not march the whole map.
        """
        args = (kind, obstacle, collision, goal, agent, radius, goal_band, precheck)
        outcome = self._stage_once(*args, where=where)
        if where == WHOLE_OR_DETOUR and not outcome.reachable and outcome.window != full_window(self.shape):
            outcome = self._stage_once(*args, where=WHOLE_MAP)
        return outcome

    def _stage_once(
        self,
        kind: StageKind,
        obstacle: np.ndarray,
        collision: np.ndarray,
        goal: np.ndarray,
        agent: np.ndarray,
        radius: int,
        goal_band: bool,
        precheck: bool,
        where: FieldScope,
    ) -> StageOutcome:
        key = (kind, radius)
        cached = self._fields.get(key)
        same_goal = cached is not None and np.array_equal(cached.goal, goal)
        window, on_detour = self._choose_window(cached if same_goal else None, goal, agent, where)
        sl = window.slices
        collision_w = collision[sl]
        blocked = self.dilated(obstacle, radius)[sl] | collision_w
        goal_w = goal[sl]
        band_w = self._goal_band(goal_w, radius) if goal_band else goal_w
        traversable = ~blocked | band_w
        local = agent - np.array([window.r0, window.c0], dtype=float)
        cand = self._disk_cells(local, window.shape)
        if cached is not None and same_goal and cached.window == window and self._may_reuse(
            cached, traversable, collision_w, cand, local
        ):
            cached.age += 1
            fmm = cached.field
        else:
            verdict = self._unreachable_field(traversable | goal_w, goal_w, cand) if precheck else None
            if verdict is not None:
                fmm = verdict
                self.stats["prechecked_unreachable"] += 1
            else:
                fmm = distance_field(traversable, goal_w, self.cell_m, self.cfg.fmm_order)
                self.stats["fmm_runs"] += 1
            self._fields[key] = CachedField(
                window=window, goal=goal.copy(), traversable=traversable, collision=collision_w.copy(),
                field=fmm, cell_m=self.cell_m, on_detour=on_detour,
            )
        los = traversable
        ar, ac = int(local[0]), int(local[1])
        if not traversable[ar, ac]:
            # Inside the dilated obstacles (pushed against a wall, or a spurious obstacle
            # mapped where the agent stands): see past the dilation, and take the agent's own
            # 3x3 neighbourhood as free, since its body stands there.
            los = ~(obstacle[sl] | collision_w) | band_w
            los[max(0, ar - 1) : ar + 2, max(0, ac - 1) : ac + 2] = True
        outcome = self._best_cell(fmm, los, cand, local, window)
        self._remember_detour(self._fields[key], fmm, outcome, agent)
        return outcome

    # ------------------------------------------------------------------ re-use
    def _may_reuse(
        self, cached: CachedField, traversable: np.ndarray, collision_w: np.ndarray, cand: np.ndarray, local: np.ndarray
    ) -> bool:
        cfg = self.cfg
        if not cfg.reuse_field:
            return False
        if len(cand) and np.isnan(cached.field[cand[:, 0], cand[:, 1]]).any():
            return False  # the agent reached a part that field never computed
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

    @staticmethod
    def _unreachable_field(free: np.ndarray, goal_w: np.ndarray, cand: np.ndarray) -> np.ndarray | None:
        """A field proving the goal unreachable from every candidate cell, or None if it may not be.

        Labels fast marching's (4-connected) components: when no candidate shares one with a
        goal cell, the goal is unreachable, and the result marks the components without a goal
        +inf and the others NaN ("not computed": a candidate there forces a real field).
        Costs a labelling (~1 ms on 480x480) instead of marching the whole open map.
        """
        labels, _ = ndimage.label(free)
        goal_labels = np.unique(labels[goal_w])
        goal_labels = goal_labels[goal_labels > 0]
        near = labels[cand[:, 0], cand[:, 1]] if len(cand) else np.empty(0, dtype=labels.dtype)
        if np.isin(near[near > 0], goal_labels).any():
            return None
        return np.where(np.isin(labels, goal_labels), np.nan, np.inf)

    # ------------------------------------------------------------------ windows
    def _choose_window(
        self, cached: CachedField | None, goal: np.ndarray, agent: np.ndarray, where: FieldScope
    ) -> tuple[Window, bool]:
        """The window to march on, and whether it is a detour window."""
        full = full_window(self.shape)
        if where == WHOLE_MAP or not self.cfg.use_window:
            return full, False
        box = bounding_box(goal)
        keep = self.cfg.window_keep_inside_m / self.cell_m
        if cached is not None and (box is None or cached.window.contains_box(box)):
            if cached.path_window is not None and self._well_inside(cached.path_window, agent, keep):
                return cached.path_window, True  # a detour found on the whole map: plan around it
            usable = where == WINDOW or cached.window == full or cached.on_detour
            if usable and self._well_inside(cached.window, agent, keep):
                return cached.window, cached.on_detour
        if where == WHOLE_OR_DETOUR:
            return full, False
        return window_around(self.shape, box, agent, self._margin_cells), False

    def _remember_detour(self, entry: CachedField, fmm: np.ndarray, outcome: StageOutcome, agent: np.ndarray) -> None:
        """After a whole-map field, keep the box of its path as the window for recomputes."""
        if not self.cfg.use_window or entry.window != full_window(self.shape):
            return
        if outcome.stg_rc is None or entry.path_window is not None:
            return
        path = descent_box(fmm, outcome.stg_rc, max_steps=4 * sum(self.shape))
        grown = window_around(self.shape, path, agent, self._margin_cells)
        if grown != entry.window:
            entry.path_window = grown

    @property
    def _margin_cells(self) -> int:
        return int(math.ceil(self.cfg.window_margin_m / self.cell_m))

    def _well_inside(self, window: Window, agent: np.ndarray, margin: float) -> bool:
        """Agent at least ``margin`` cells from every window side that is not the map's edge."""
        r, c = float(agent[0]), float(agent[1])
        height, width = self.shape
        return (
            (window.r0 == 0 or r >= window.r0 + margin)
            and (window.r1 == height or r <= window.r1 - margin)
            and (window.c0 == 0 or c >= window.c0 + margin)
            and (window.c1 == width or c <= window.c1 - margin)
            and window.contains(agent)
        )

    # ------------------------------------------------------------------ next cell
    def _best_cell(
        self, fmm: np.ndarray, los: np.ndarray, cand: np.ndarray, local: np.ndarray, window: Window
    ) -> StageOutcome:
        """Lowest-distance candidate in straight-line sight; the agent's distance through it."""
        none = StageOutcome(math.inf, None, window)
        if len(cand) == 0:
            return none
        values = fmm[cand[:, 0], cand[:, 1]]
        ok = np.isfinite(values)
        if not ok.any():
            return none
        cand, values = cand[ok], values[ok]
        offsets = cand + 0.5 - local
        steps = int(math.ceil(self.reach_cells * LOS_SAMPLES_PER_CELL)) + 2
        t = np.linspace(0.0, 1.0, steps)
        points = np.floor(local[None, None, :] + t[None, :, None] * offsets[:, None, :]).astype(int)
        visible = los[points[..., 0], points[..., 1]].all(axis=1)
        if not visible.any():
            return none
        cand, values, offsets = cand[visible], values[visible], offsets[visible]
        gap_m = np.hypot(offsets[:, 0], offsets[:, 1]) * self.cell_m
        distance = float(np.min(values + gap_m))
        best = int(np.lexsort((gap_m, values))[0])  # lowest value, then nearest
        stg = (int(cand[best, 0]) + window.r0, int(cand[best, 1]) + window.c0)
        return StageOutcome(distance, stg, window, field=fmm, los=los)

    def _disk_cells(self, local: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """(N, 2) window cells whose centres are within one forward step of the agent."""
        reach = self.reach_cells
        r_lo, r_hi = max(0, int(math.floor(local[0] - reach))), min(shape[0], int(math.floor(local[0] + reach)) + 1)
        c_lo, c_hi = max(0, int(math.floor(local[1] - reach))), min(shape[1], int(math.floor(local[1] + reach)) + 1)
        rows, cols = np.mgrid[r_lo:r_hi, c_lo:c_hi]
        inside = np.hypot(rows + 0.5 - local[0], cols + 0.5 - local[1]) <= reach + 1e-9
        return np.stack([rows[inside], cols[inside]], axis=1)

    @staticmethod
    def _goal_band(goal_w: np.ndarray, radius: int) -> np.ndarray:
        """Goal cells and cells within ``radius`` of them (computed on the goal's box only).

        A target is itself an obstacle, so its dilation would wall it off; the band lets
        the field reach the goal cells (the agent STOPs well before entering it).
        """
        out = np.zeros(goal_w.shape, dtype=bool)
        box = bounding_box(goal_w)
        if box is None:
            return out
        r0, r1 = max(0, box.r0 - radius), min(goal_w.shape[0], box.r1 + radius)
        c0, c1 = max(0, box.c0 - radius), min(goal_w.shape[1], box.c1 + radius)
        out[r0:r1, c0:c1] = dilate(goal_w[r0:r1, c0:c1], radius)
        return out


def lookahead_turns(
    outcome: StageOutcome,
    agent: np.ndarray,
    heading: float,
    turn_rad: float,
    reach_cells: float,
    turn_cost_m: float,
) -> int | None:
    """Turns (+ left, - right, 0 = go) towards the best heading the action set can take.

    Each heading heading + k * turn is scored by the field at the end of one straight
    forward step from here, plus ``turn_cost_m`` per turn needed; a step whose line crosses a
    blocked cell or leaves the window does not count, nor one that gets no nearer than the
    agent is now. Turning one step towards the best heading keeps it the best (its cost
    drops by one turn, no other's drops more), so the choice does not oscillate. None when
    no heading qualifies.
    """
    if outcome.field is None or outcome.los is None:
        return None
    count = max(1, int(round(2.0 * math.pi / turn_rad)))
    ks = np.arange(-((count - 1) // 2), count // 2 + 1)
    angles = heading + ks * turn_rad
    local = agent - np.array([outcome.window.r0, outcome.window.c0], dtype=float)
    direction = np.stack([np.sin(angles), np.cos(angles)], axis=1)  # (row, col) = (+y, +x)
    t = np.linspace(0.0, 1.0, int(math.ceil(reach_cells * LOS_SAMPLES_PER_CELL)) + 2)
    points = np.floor(local[None, None, :] + reach_cells * t[None, :, None] * direction[:, None, :]).astype(int)
    height, width = outcome.field.shape
    inside = ((points >= 0) & (points < np.array([height, width]))).all(axis=(1, 2))
    clipped = np.clip(points, 0, np.array([height - 1, width - 1]))
    clear = inside & outcome.los[clipped[..., 0], clipped[..., 1]].all(axis=1)
    ends = clipped[:, -1]
    value = outcome.field[ends[:, 0], ends[:, 1]]
    ok = clear & np.isfinite(value) & (value < outcome.distance_m)
    if not ok.any():
        return None
    score = np.where(ok, value + np.abs(ks) * turn_cost_m, np.inf)
    return int(ks[int(np.argmin(score))])
