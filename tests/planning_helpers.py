"""A simulated point robot and an independent geodesic check for the planner's tests."""

from __future__ import annotations

import heapq
import math

import numpy as np
from scipy import ndimage

from objnav.planning import FMMPlanner
from objnav.types import Action

CELL = 0.05
STEP = 0.25
TURN = math.radians(30.0)


def geodesic_cells(free: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """8-connected Dijkstra (steps 1 and sqrt 2) from ``sources`` over ``free``: an
    independent check that over-estimates true geodesics by at most 8%."""
    dist = np.full(free.shape, np.inf)
    heap = [(0.0, int(r), int(c)) for r, c in zip(*np.nonzero(sources))]
    for _, r, c in heap:
        dist[r, c] = 0.0
    heapq.heapify(heap)
    moves = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        d, r, c = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc, w in moves:
            nr, nc = r + dr, c + dc
            if 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc] and d + w < dist[nr, nc]:
                dist[nr, nc] = d + w
                heapq.heappush(heap, (d + w, nr, nc))
    return dist


class PointRobot:
    """0.25 m forward / 30 deg turns on a true occupancy grid; a blocked move stays put.

    Navigable: cell centres farther than the agent radius from every obstacle cell's
    centre, less half a cell (the obstacle's extent). A forward move is blocked when any
    point along it lands in a non-navigable cell.
    """

    def __init__(self, occupancy: np.ndarray, rc: tuple[float, float], heading: float, radius_m: float = 0.18):
        clearance = ndimage.distance_transform_edt(~occupancy) * CELL
        self.navigable = clearance > radius_m + CELL / 2
        self.rc = np.array(rc, dtype=float)
        self.heading = heading
        self.collisions = 0

    def act(self, action: Action) -> None:
        if action == Action.TURN_LEFT:
            self.heading += TURN
        elif action == Action.TURN_RIGHT:
            self.heading -= TURN
        elif action == Action.MOVE_FORWARD:
            step = STEP / CELL * np.array([math.sin(self.heading), math.cos(self.heading)])
            for t in np.linspace(0.1, 1.0, 10):
                r, c = np.floor(self.rc + t * step).astype(int)
                if not self.navigable[r, c]:
                    self.collisions += 1
                    return
            self.rc = self.rc + step


def drive(planner: FMMPlanner, robot: PointRobot, known: np.ndarray, goal: np.ndarray, steps: int,
          reveal: np.ndarray | None = None, reveal_m: float = 2.5) -> list:
    """Run the planner on the robot; ``reveal`` (true obstacles) is mapped within reveal_m."""
    results = []
    rows, cols = np.mgrid[: known.shape[0], : known.shape[1]]
    for _ in range(steps):
        if reveal is not None:
            near = np.hypot(rows + 0.5 - robot.rc[0], cols + 0.5 - robot.rc[1]) * CELL <= reveal_m
            known |= reveal & near
        result = planner.plan(known, goal, robot.rc, robot.heading, stop_when_reached=True)
        results.append(result)
        if result.action == Action.STOP:
            break
        robot.act(result.action)
    return results


def wall_world(size: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """A 6 m room, a wall across 4 m of it, a 3x3-cell target behind the wall."""
    occ = np.zeros((size, size), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:80, 60] = True  # wall from the top edge down to row 79, at x = 3 m
    target = np.zeros_like(occ)
    target[30:33, 95:98] = True
    occ |= target
    return occ, target


def cluttered_map(seed: int, size: int = 200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((size, size), dtype=bool)
    for _ in range(12):
        r, c = rng.integers(20, size - 20, 2)
        if rng.random() < 0.5:
            obstacle[r, c : c + rng.integers(10, 40)] = True
        else:
            obstacle[r : r + rng.integers(10, 40), c] = True
    return obstacle
