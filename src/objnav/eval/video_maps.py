"""The map panel of episode videos: the agent's own semantic map, or the true plan.

:class:`AgentMapPanel` draws an agent's :class:`~objnav.agents.base.MapDebugState` (as
:class:`ModularAgent` gives it): its ``global_maps`` (K, G, G) in the channel layout of
:mod:`objnav.mapping.channels`, ``trajectory`` and ``agent_rc`` (continuous (row, col)
global cells), ``heading`` (radians CCW from the start frame's +x), the ``long_term_goal``
mask and the ``target_cells`` believed to be the target. Map row r grows with +y, so the
panel is flipped to show +y up. The view is the bounding box of everything seen so
far (it only grows, so the picture does not jump).

:class:`PlanPanel` rasterises the ground-truth plan once per episode (matplotlib) and then
draws the true trajectory on a copy each step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from objnav.agents.base import MapDebugState
from objnav.eval.drawing import draw_disc, draw_heading, draw_polyline, resize_nearest
from objnav.mapping.channels import EXPLORED, FIRST_CATEGORY, OBSTACLE
from objnav.sim.categories import GOAL_CATEGORIES
from objnav.sim.pictures import category_color

UNKNOWN_RGB = (255, 255, 255)
EXPLORED_RGB = (222, 222, 222)
OBSTACLE_RGB = (80, 80, 80)
TRAJECTORY_RGB = (30, 90, 220)
AGENT_RGB = (20, 20, 20)
GOAL_RGB = (255, 220, 0)  # no category uses yellow (chair is red, bed orange)
TARGET_RGB = (255, 0, 255)
MIN_VIEW_CELLS = 120  # show at least 6 m at 5 cm cells
VIEW_MARGIN_CELLS = 12
AGENT_RADIUS_PX = 2.0
HEADING_LENGTH_PX = 6.0
GOAL_RADIUS_PX = 3.0
GOAL_DISC_MAX_CELLS = 4
PLAN_DPI = 100
LABEL_MIN_PANEL_PX = 200
TARGET_RING_PX = 4.0
REGION_ALPHA = 0.35  # success region tint over the plan
MAP_THRESHOLD = 0.5


def _numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def _rgb(color: tuple[float, float, float]) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in color)  # type: ignore[return-value]


class AgentMapPanel:
    """The agent's map (see the module docstring), cropped to what it has seen."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._box: tuple[int, int, int, int] | None = None  # r0, r1, c0, c1 (end exclusive)
        self._colors = np.array([_rgb(category_color(c)) for c in GOAL_CATEGORIES], dtype=np.uint8)

    def render(self, state: MapDebugState) -> np.ndarray:
        maps = _numpy(state.global_maps)
        if maps.ndim != 3 or maps.shape[0] < FIRST_CATEGORY or maps.shape[1] != maps.shape[2]:
            raise ValueError(f"debug_state().global_maps must be (K, G, G) with K >= {FIRST_CATEGORY}, "
                             f"got {maps.shape}")
        g = maps.shape[-1]
        traj = _numpy(state.trajectory).astype(np.float64).reshape(-1, 2)
        traj = np.concatenate([traj, _numpy(state.agent_rc).astype(np.float64).reshape(1, 2)])
        explored = maps[EXPLORED] > MAP_THRESHOLD
        rows, cols = np.flatnonzero(explored.any(axis=1)), np.flatnonzero(explored.any(axis=0))
        corners = np.floor(traj).astype(int)
        if len(rows):
            corners = np.concatenate([corners, [[rows[0], cols[0]], [rows[-1], cols[-1]]]])
        r0, r1, c0, c1 = self._grow(corners, g)
        window = (slice(r0, r1), slice(c0, c1))  # colour only the visible part of the map
        img = np.empty((r1 - r0, c1 - c0, 3), dtype=np.uint8)
        img[:] = UNKNOWN_RGB
        img[explored[window]] = EXPLORED_RGB
        img[maps[(OBSTACLE, *window)] > MAP_THRESHOLD] = OBSTACLE_RGB
        for c in range(min(len(GOAL_CATEGORIES), maps.shape[0] - FIRST_CATEGORY)):
            img[maps[(FIRST_CATEGORY + c, *window)] > MAP_THRESHOLD] = self._colors[c]
        goal = _mask(state.long_term_goal, g)
        img[goal[window]] = GOAL_RGB
        img[_mask(state.target_cells, g)[window]] = TARGET_RGB
        panel = np.ascontiguousarray(resize_nearest(img[::-1], self.size, self.size))  # +y up
        scale = self.size / (r1 - r0)

        def to_px(rc: np.ndarray) -> np.ndarray:
            rc = np.asarray(rc, dtype=np.float64).reshape(-1, 2)
            return np.stack([(rc[:, 1] - c0) * scale, (r1 - rc[:, 0]) * scale], axis=1)

        cells = np.argwhere(goal)
        if 0 < len(cells) <= GOAL_DISC_MAX_CELLS:  # a point goal would be invisible at this scale
            col, row = to_px(cells.mean(axis=0) + 0.5)[0]
            draw_disc(panel, col, row, GOAL_RADIUS_PX, GOAL_RGB)
        if len(traj):
            px = to_px(traj)
            draw_polyline(panel, px, TRAJECTORY_RGB)
            draw_disc(panel, px[-1, 0], px[-1, 1], AGENT_RADIUS_PX, AGENT_RGB)
            draw_heading(panel, px[-1, 0], px[-1, 1], float(state.heading), HEADING_LENGTH_PX, AGENT_RGB)
        return panel

    def _grow(self, cells: np.ndarray, g: int) -> tuple[int, int, int, int]:
        """A square view holding ``cells`` and every earlier view, clamped to the map."""
        if len(cells):
            lo = cells.min(axis=0) - VIEW_MARGIN_CELLS
            hi = cells.max(axis=0) + 1 + VIEW_MARGIN_CELLS
            if self._box is not None:
                lo = np.minimum(lo, [self._box[0], self._box[2]])
                hi = np.maximum(hi, [self._box[1], self._box[3]])
        elif self._box is not None:
            return self._box
        else:
            lo, hi = np.array([g // 2, g // 2]), np.array([g // 2, g // 2])
        span = int(min(g, max(MIN_VIEW_CELLS, *(hi - lo))))
        centre = (lo + hi) / 2.0
        start = np.clip(np.round(centre - span / 2.0).astype(int), 0, g - span)
        self._box = (int(start[0]), int(start[0]) + span, int(start[1]), int(start[1]) + span)
        return self._box


def _mask(value: Any, g: int) -> np.ndarray:
    """A (G, G) bool mask from a debug-state field (None: empty)."""
    if value is None:
        return np.zeros((g, g), dtype=bool)
    m = _numpy(value).astype(bool)
    if m.shape != (g, g):
        raise ValueError(f"debug_state() mask of shape {m.shape} does not match the ({g}, {g}) map")
    return m


class PlanPanel:
    """Ground-truth top-down plan of the episode's house with its target objects ringed."""

    def __init__(self, house: Any, episode: Any, size: int) -> None:
        import matplotlib.pyplot as plt

        from objnav.sim.pictures import draw_plan

        fig = plt.figure(figsize=(size / PLAN_DPI, size / PLAN_DPI), dpi=PLAN_DPI)
        try:
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            draw_plan(ax, house.scene, house.navgrid)
            ax.set_title("")  # draw_plan falls back to the scene name for an empty title
            legend = ax.get_legend()
            if legend is not None:
                legend.remove()
            if size < LABEL_MIN_PANEL_PX:  # room names would be unreadable blots
                for text in list(ax.texts):
                    text.remove()
            ax.set_axis_off()
            fig.canvas.draw()
            width, height = fig.canvas.get_width_height()
            self.background = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
            o, ex, ey = ax.transData.transform(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
        finally:
            plt.close(fig)
        if self.background.shape[:2] != (size, size):
            self.background = np.ascontiguousarray(resize_nearest(self.background, size, size))
            o, ex, ey = o * size / width, ex * size / width, ey * size / height
            height = size
        # world (x, y) -> pixel (col, row): display y grows upwards, rows downwards.
        self._origin = np.array([o[0], height - o[1]])
        self._axes = np.array([[ex[0] - o[0], -(ex[1] - o[1])], [ey[0] - o[0], -(ey[1] - o[1])]])
        self._tint_region(house, episode)
        for goal in episode.goals:
            col, row = self.to_pixels(np.array([goal.position[:2]]))[0]
            draw_disc(self.background, col, row, TARGET_RING_PX, TARGET_RGB, ring=True)

    def _tint_region(self, house: Any, episode: Any) -> None:
        """Tint the pixels over the target's success region (exact: pixel centre -> grid cell)."""
        goal = house.goals.region(episode.object_category)
        if goal is None:
            return
        h, w = self.background.shape[:2]
        cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        pix = np.stack([cols.ravel(), rows.ravel()], axis=1)
        xy = (pix - self._origin) @ np.linalg.inv(self._axes)
        rc = house.navgrid.world_to_cell(xy).astype(int)
        ok = house.navgrid.in_bounds(rc)
        inside = np.zeros(len(rc), dtype=bool)
        inside[ok] = goal.region[rc[ok, 0], rc[ok, 1]]
        flat = self.background.reshape(-1, 3)
        flat[inside] = (REGION_ALPHA * np.array(TARGET_RGB) + (1 - REGION_ALPHA) * flat[inside]).astype(np.uint8)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World (N, 2) metres -> (N, 2) pixel (col, row)."""
        return self._origin + np.asarray(xy, dtype=np.float64).reshape(-1, 2) @ self._axes

    def render(self, trajectory_xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
        img = self.background.copy()
        px = self.to_pixels(trajectory_xy)
        draw_polyline(img, px, TRAJECTORY_RGB)
        draw_disc(img, px[-1, 0], px[-1, 1], AGENT_RADIUS_PX, AGENT_RGB)
        draw_heading(img, px[-1, 0], px[-1, 1], float(pose[2]), HEADING_LENGTH_PX, AGENT_RGB)
        return img
