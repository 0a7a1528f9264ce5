"""Collision map: cells found blocked by bumping into them, for obstacles the map missed.

Depth misses some obstacles (below the camera's view, thin legs, glass). When a
MOVE_FORWARD moves the agent less than a fraction of the commanded step, the obstacle is
right in front of its body: a rectangle there is marked blocked and the planner treats it
as an obstacle (not dilated further: it already spans the agent's width).
"""

from __future__ import annotations

import math

import numpy as np

from objnav.types import Action


class CollisionMap:
    """(H, W) bool map of cells blocked by observed collisions.

    Rectangle (in metres, in the agent's frame: x ahead, y to its left): from ``offset_m``
    (the body's front, the agent radius) to ``offset_m + depth_m`` ahead, ``width_m`` wide,
    centred on the heading; a cell is marked when its centre lies inside.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        cell_m: float,
        offset_m: float,
        depth_m: float,
        width_m: float,
        min_fraction: float,
    ) -> None:
        if cell_m <= 0 or depth_m <= 0 or width_m <= 0 or offset_m < 0:
            raise ValueError("CollisionMap: cell_m, depth_m and width_m must be positive, offset_m >= 0")
        self.shape = shape
        self.cell_m = cell_m
        self.offset_m = offset_m
        self.depth_m = depth_m
        self.width_m = width_m
        self.min_fraction = min_fraction
        self.mask = np.zeros(shape, dtype=bool)

    def clear(self) -> None:
        """Forget every collision (a fallback when they make the goal unreachable)."""
        self.mask[:] = False

    def update(
        self,
        prev_rc: np.ndarray,
        curr_rc: np.ndarray,
        heading: float,
        action: Action,
        step_m: float,
    ) -> bool:
        """After ``action`` took the agent from ``prev_rc`` to ``curr_rc`` (cells), mark a collision.

        Only a MOVE_FORWARD that covered less than ``min_fraction`` of ``step_m`` counts.
        ``heading`` is the heading the move was made with. Returns whether cells were marked.
        """
        if action != Action.MOVE_FORWARD:
            return False
        moved_m = float(np.hypot(*(np.asarray(curr_rc, float) - np.asarray(prev_rc, float)))) * self.cell_m
        if moved_m >= self.min_fraction * step_m:
            return False
        self.mark_ahead(curr_rc, heading)
        return True

    def mark_ahead(self, agent_rc: np.ndarray, heading: float) -> np.ndarray:
        """Mark the rectangle in front of an agent at ``agent_rc`` facing ``heading``; return it."""
        rect = self.rectangle(agent_rc, heading)
        self.mask |= rect
        return rect

    def rectangle(self, agent_rc: np.ndarray, heading: float) -> np.ndarray:
        """(H, W) bool: cells whose centres lie in the blocked rectangle (nothing is marked)."""
        out = np.zeros(self.shape, dtype=bool)
        ar, ac = float(agent_rc[0]), float(agent_rc[1])
        reach = (self.offset_m + self.depth_m + self.width_m) / self.cell_m + 1
        r0, r1 = max(0, int(ar - reach)), min(self.shape[0], int(ar + reach) + 1)
        c0, c1 = max(0, int(ac - reach)), min(self.shape[1], int(ac + reach) + 1)
        if r0 >= r1 or c0 >= c1:
            return out
        rows, cols = np.mgrid[r0:r1, c0:c1]
        dy = (rows + 0.5 - ar) * self.cell_m  # +row is +y
        dx = (cols + 0.5 - ac) * self.cell_m
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        ahead = dx * cos_h + dy * sin_h
        left = -dx * sin_h + dy * cos_h
        inside = (
            (ahead >= self.offset_m)
            & (ahead <= self.offset_m + self.depth_m)
            & (np.abs(left) <= self.width_m / 2.0)
        )
        out[r0:r1, c0:c1] = inside
        return out
