"""The shapes a floor plan is made of: rooms as rectangles, doorways, the plan itself.

Shared by room subdivision (:mod:`objnav.sim.plan_layout`), door placement
(:mod:`objnav.sim.plan_doors`) and everything that builds on a plan (walls, furniture).
All coordinates sit on a :data:`GRID_M` grid.
"""

from __future__ import annotations

from dataclasses import dataclass

GRID_M = 0.05
# Plan coordinates are sums of grid steps, so float error leaves them a hair off the grid:
# two walls or room edges closer than PLAN_EPS_M are the same line, and coordinates used as
# keys (wall lines, door gaps) are rounded to PLAN_ROUND_DIGITS decimals (1 um) first.
PLAN_EPS_M = 1e-6
PLAN_ROUND_DIGITS = 6


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle [x0, x1] x [y0, y1]."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def depth(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.width * self.depth

    def polygon(self) -> list[tuple[float, float]]:
        """Counter-clockwise corners."""
        return [(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)]


@dataclass
class PlanDoor:
    """A doorway in the wall between two rooms: clear ``width`` centred at ``center``."""

    rooms: tuple[int, int]
    center: tuple[float, float]
    width: float
    axis: str  # "x": the wall runs along x (it lies at constant y)


@dataclass
class FloorPlan:
    room_types: list[str]
    rects: list[Rect]
    doors: list[PlanDoor]
    shape: str  # "rectangle" or "L"

    @property
    def bounds(self) -> Rect:
        return Rect(
            min(r.x0 for r in self.rects),
            min(r.y0 for r in self.rects),
            max(r.x1 for r in self.rects),
            max(r.y1 for r in self.rects),
        )


def snap(v: float) -> float:
    """``v`` on the plan's grid."""
    return round(v / GRID_M) * GRID_M
