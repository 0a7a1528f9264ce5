"""Placing furniture in one room without blocking it.

A :class:`RoomLayout` knows the room's interior (inside the wall faces), the door zones
that must stay empty, and what is already placed. A candidate pose for a
:class:`Group` (an object, or a bed with nightstands, a table with chairs ...) is
accepted only if it stays inside, misses the door zones and the other objects' boxes,
and keeps the room passable: on a 5 cm raster, the floor free for a robot of the agent's
radius must still join every doorway in one component that holds nearly all free floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from objnav.embodiment import AGENT_HEIGHT_M, AGENT_RADIUS_M, OBSTACLE_MIN_HEIGHT_M
from objnav.sim.config import NAV_CELL_M
from objnav.sim.plan_geometry import Rect
from objnav.sim.objects import Item
from objnav.sim.shapes import moved, turned_aabb

# Quarter turns that put an object's back (local y = 0) against each wall.
SIDE_TURN = {"S": 0, "E": 1, "N": 2, "W": 3}
SIDES = ("S", "E", "N", "W")
WALL_GAP_M = 0.01  # furniture stands this far off the wall face
GROUP_SPACING_M = 0.05  # free margin a group keeps to other objects unless its recipe says otherwise
MAIN_COMPONENT_FRACTION = 0.9  # free floor outside the doorways' component must stay below 10 %
MAX_BLOCKED_FRACTION = 0.55  # never fill more of a room's floor than this
EPS = 1e-6  # float slack of box tests (metres) and of raster cell rounding (cells); not plan_geometry.PLAN_EPS_M
SURFACE_MARGIN_M = 0.02  # small things stand this far inside the edge of a table or shelf
SURFACE_SPACING_M = 0.02
WINDOW_ATTEMPTS = 6  # poses tried inside each wall's longest free stretch


@dataclass
class Member:
    """An item inside a group: turned by ``turn`` quarter turns, then shifted by ``offset``."""

    item: Item
    turn: int = 0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def local_aabb(self) -> np.ndarray:
        return turned_aabb(self.item.aabb(), self.turn, np.asarray(self.offset))


@dataclass
class Group:
    """Items placed together; ``spacing`` is the free margin kept to other objects."""

    members: list[Member]
    spacing: float = GROUP_SPACING_M

    @classmethod
    def of(cls, item: Item, spacing: float = GROUP_SPACING_M) -> "Group":
        return cls([Member(item)], spacing)

    def member_aabbs(self) -> list[np.ndarray]:
        return [m.local_aabb() for m in self.members]

    def aabb(self) -> np.ndarray:
        boxes = np.stack(self.member_aabbs())
        return np.concatenate([boxes[:, :3].min(axis=0), boxes[:, 3:].max(axis=0)])


@dataclass
class Placed:
    """An item in world coordinates, with its box, room and the surfaces on it (world boxes)."""

    item: Item
    aabb: np.ndarray
    room_id: int
    surfaces: list[np.ndarray] = field(default_factory=list)


def _overlap_2d(a: np.ndarray, b: np.ndarray, pad: float = 0.0) -> bool:
    return bool(
        a[0] < b[3] + pad - EPS and b[0] < a[3] + pad - EPS and a[1] < b[4] + pad - EPS and b[1] < a[4] + pad - EPS
    )


def _overlap_3d(a: np.ndarray, b: np.ndarray, pad: float = 0.0) -> bool:
    return _overlap_2d(a, b, pad) and bool(a[2] < b[5] - EPS and b[2] < a[5] - EPS)


def blocks_robot(aabb: np.ndarray) -> bool:
    """Does a box reach into the height band the navigable grid treats as obstacle?"""
    return bool(aabb[5] > OBSTACLE_MIN_HEIGHT_M and aabb[2] < AGENT_HEIGHT_M)


@dataclass
class RoomLayout:
    """Occupancy of one room while it is being furnished."""

    room_id: int
    interior: Rect
    door_zones: list[np.ndarray]  # 2-D boxes (x0, y0, _, x1, y1, _) kept empty
    door_points: list[tuple[float, float]]  # points just inside each doorway
    placed: list[Placed] = field(default_factory=list)
    cell: float = NAV_CELL_M
    radius: float = AGENT_RADIUS_M

    def __post_init__(self) -> None:
        nx = max(1, int(np.ceil(self.interior.width / self.cell - EPS)))
        ny = max(1, int(np.ceil(self.interior.depth / self.cell - EPS)))
        self._blocked = np.zeros((ny, nx), dtype=bool)
        self._door_cells = [self._cell_of(p) for p in self.door_points]

    def _cell_of(self, p: tuple[float, float]) -> tuple[int, int]:
        i = int(np.clip((p[0] - self.interior.x0) / self.cell, 0, self._blocked.shape[1] - 1))
        j = int(np.clip((p[1] - self.interior.y0) / self.cell, 0, self._blocked.shape[0] - 1))
        return j, i

    def _mark(self, grid: np.ndarray, aabb: np.ndarray) -> None:
        i0 = int(np.floor((aabb[0] - self.interior.x0) / self.cell + EPS))
        i1 = int(np.ceil((aabb[3] - self.interior.x0) / self.cell - EPS))
        j0 = int(np.floor((aabb[1] - self.interior.y0) / self.cell + EPS))
        j1 = int(np.ceil((aabb[4] - self.interior.y0) / self.cell - EPS))
        grid[max(j0, 0) : max(j1, 0), max(i0, 0) : max(i1, 0)] = True

    def fits(self, boxes: list[np.ndarray], spacing: float) -> bool:
        r = self.interior
        for bb in boxes:
            if bb[0] < r.x0 - EPS or bb[1] < r.y0 - EPS or bb[3] > r.x1 + EPS or bb[4] > r.y1 + EPS:
                return False
            if any(_overlap_2d(bb, z) for z in self.door_zones):
                return False
            if any(_overlap_3d(bb, p.aabb, spacing) for p in self.placed):
                return False
        return True

    def passable(self, boxes: list[np.ndarray]) -> bool:
        """Would the room stay traversable between its doors with these boxes added?"""
        grid = self._blocked.copy()
        for bb in boxes:
            if blocks_robot(bb):
                self._mark(grid, bb)
        if grid.mean() > MAX_BLOCKED_FRACTION:
            return False
        free = np.pad(~grid, 1, constant_values=False)
        clear = ndimage.distance_transform_edt(free)[1:-1, 1:-1] * self.cell - self.cell / 2 > self.radius
        labels, n = ndimage.label(clear)
        if n == 0:
            return False
        if not self._door_cells:  # a one-room house: keep its largest free patch whole
            main = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
        else:
            ids = {int(labels[c]) for c in self._door_cells}
            if 0 in ids or len(ids) != 1:
                return False
            main = ids.pop()
        return bool((labels == main).sum() >= MAIN_COMPONENT_FRACTION * clear.sum())

    def _pose(
        self,
        rng: np.random.Generator,
        gbb: np.ndarray,
        mode: str,
        sides: tuple[str, ...],
        margin: float,
        window: tuple[float, float] | None,
    ) -> tuple[int, np.ndarray] | None:
        """Draw a turn and offset for a group with bounds ``gbb``: to a wall, a corner, or free."""
        r = self.interior
        if mode == "free":
            k = int(rng.integers(4))
            bb = turned_aabb(gbb, k, np.zeros(3))
            lo_x, hi_x = r.x0 + margin - bb[0], r.x1 - margin - bb[3]
            lo_y, hi_y = r.y0 + margin - bb[1], r.y1 - margin - bb[4]
            if hi_x < lo_x or hi_y < lo_y:
                return None
            return k, np.array([rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y), 0.0])
        lengths = np.array([r.width if s in "SN" else r.depth for s in sides])
        side = sides[int(rng.choice(len(sides), p=lengths / lengths.sum()))]
        k = SIDE_TURN[side]
        bb = turned_aabb(gbb, k, np.zeros(3))
        w0, w1 = window or ((r.x0, r.x1) if side in "SN" else (r.y0, r.y1))
        if side in "SN":
            lo, hi = w0 - bb[0], w1 - bb[3]
            across = r.y0 + WALL_GAP_M - bb[1] if side == "S" else r.y1 - WALL_GAP_M - bb[4]
        else:
            lo, hi = w0 - bb[1], w1 - bb[4]
            across = r.x1 - WALL_GAP_M - bb[3] if side == "E" else r.x0 + WALL_GAP_M - bb[0]
        if hi < lo:
            return None
        if mode == "corner":
            along = lo + WALL_GAP_M if rng.random() < 0.5 else hi - WALL_GAP_M
            if hi - lo < 2 * WALL_GAP_M:
                along = (lo + hi) / 2
        else:
            along = rng.uniform(lo, hi)
        t = np.array([along, across, 0.0]) if side in "SN" else np.array([across, along, 0.0])
        return k, t

    def place(
        self,
        rng: np.random.Generator,
        group: Group,
        mode: str = "wall",
        attempts: int = 30,
        sides: tuple[str, ...] = SIDES,
        margin: float = 0.0,
        window: tuple[float, float] | None = None,
    ) -> list[Placed] | None:
        """Try ``attempts`` random poses; commit and return the placed items of the first good one.

        ``window`` limits wall and corner poses to that stretch along the wall.
        """
        local = group.member_aabbs()
        gbb = np.concatenate([np.min(local, axis=0)[:3], np.max(local, axis=0)[3:]])
        tries: list[tuple[tuple[str, ...], tuple[float, float] | None, int]] = [(sides, window, attempts)]
        if mode == "wall" and window is None:
            # Then aim at the longest stretch of each wall that is free to the group's depth.
            depth = gbb[4] - gbb[1] + group.spacing
            spans = {s: self.free_wall_span(s, depth) for s in sides}
            tries += [((s,), spans[s], WINDOW_ATTEMPTS) for s in sides if spans[s][1] - spans[s][0] >= gbb[3] - gbb[0]]
        for try_sides, try_window, n in tries:
            out = self._try(rng, group, local, gbb, mode, try_sides, margin, try_window, n)
            if out is not None:
                return out
        return None

    def _try(
        self,
        rng: np.random.Generator,
        group: Group,
        local: list[np.ndarray],
        gbb: np.ndarray,
        mode: str,
        sides: tuple[str, ...],
        margin: float,
        window: tuple[float, float] | None,
        attempts: int,
    ) -> list[Placed] | None:
        for _ in range(attempts):
            pose = self._pose(rng, gbb, mode, sides, margin, window)
            if pose is None:
                continue
            k, t = pose
            boxes = [turned_aabb(bb, k, t) for bb in local]
            if not self.fits(boxes, group.spacing) or not self.passable(boxes):
                continue
            out = []
            for m, bb in zip(group.members, boxes):
                parts = [moved(moved(p, m.turn, np.asarray(m.offset)), k, t) for p in m.item.parts]
                tops = [turned_aabb(turned_aabb(s, m.turn, np.asarray(m.offset)), k, t) for s in m.item.support_boxes()]
                out.append(Placed(Item(m.item.category, parts, m.item.support_height), bb, self.room_id, tops))
                if blocks_robot(bb):
                    self._mark(self._blocked, bb)
            self.placed.extend(out)
            return out
        return None

    def place_on(self, rng: np.random.Generator, item: Item, attempts: int = 12,
                 spacing: float = SURFACE_SPACING_M) -> Placed | None:
        """Stand a small item on a free spot of some placed item's surface (a table, a counter top).

        The item must fit the surface's footprint and headroom and touch no other object
        but its support. It stands inside its support's footprint, so the floor stays as
        passable as it was.
        """
        spots = [(p, s) for p in self.placed for s in p.surfaces]
        if not spots:
            return None
        areas = np.array([(s[3] - s[0]) * (s[4] - s[1]) for _, s in spots])
        local = item.aabb()
        for _ in range(attempts):
            support, top = spots[int(rng.choice(len(spots), p=areas / areas.sum()))]
            k = int(rng.integers(4))
            bb = turned_aabb(local, k, np.zeros(3))
            lo_x, hi_x = top[0] + SURFACE_MARGIN_M - bb[0], top[3] - SURFACE_MARGIN_M - bb[3]
            lo_y, hi_y = top[1] + SURFACE_MARGIN_M - bb[1], top[4] - SURFACE_MARGIN_M - bb[4]
            if hi_x < lo_x or hi_y < lo_y or bb[5] - bb[2] > top[5] - top[2]:
                continue
            t = np.array([rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y), top[2]])
            world = turned_aabb(local, k, t)
            if any(_overlap_3d(world, p.aabb, spacing) for p in self.placed if p is not support):
                continue
            parts = [moved(p, k, t) for p in item.parts]
            placed = Placed(Item(item.category, parts, item.support_height), world, self.room_id,
                            [turned_aabb(s, k, t) for s in item.support_boxes()])
            self.placed.append(placed)
            return placed
        return None

    def free_wall_span(self, side: str, depth: float) -> tuple[float, float]:
        """Longest stretch (start, end) of wall ``side`` whose strip ``depth`` deep is free of doors and objects."""
        r = self.interior
        if side in "SN":
            lo, hi = r.x0, r.x1
            strip = (
                np.array([r.x0, r.y0, 0, r.x1, r.y0 + depth, 0])
                if side == "S"
                else np.array([r.x0, r.y1 - depth, 0, r.x1, r.y1, 0])
            )
            ax = 0
        else:
            lo, hi = r.y0, r.y1
            strip = (
                np.array([r.x0, r.y0, 0, r.x0 + depth, r.y1, 0])
                if side == "W"
                else np.array([r.x1 - depth, r.y0, 0, r.x1, r.y1, 0])
            )
            ax = 1
        blocked = sorted(
            (float(b[ax]), float(b[ax + 3]))
            for b in [*self.door_zones, *(p.aabb for p in self.placed)]
            if _overlap_2d(strip, b)
        )
        best, cursor = (lo, lo), lo
        for b0, b1 in blocked:
            if b0 - cursor > best[1] - best[0]:
                best = (cursor, b0)
            cursor = max(cursor, b1)
        return (cursor, hi) if hi - cursor > best[1] - best[0] else best

    def side_of(self, placed: Placed) -> str:
        """The wall a placed item stands nearest to."""
        r, bb = self.interior, placed.aabb
        gaps = {"S": bb[1] - r.y0, "N": r.y1 - bb[4], "W": bb[0] - r.x0, "E": r.x1 - bb[3]}
        return min(SIDES, key=lambda s: gaps[s])
