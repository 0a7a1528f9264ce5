"""Door placement: which rooms of a plan connect, and where their doorways sit.

Doors are a random spanning tree over rooms that share enough wall, plus a few loops.
Corridors and living rooms are preferred hubs, some pairs of rooms rarely connect
(a bathroom off the kitchen), and private rooms are not passed through. All randomness
comes from the caller's ``rng``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from objnav.sim.plan_geometry import GRID_M, PLAN_EPS_M, PlanDoor, Rect, snap

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

# Spanning-tree preferences (lower = more likely a door): corridors and living rooms are hubs.
_HUB_BONUS = {"hallway": -0.7, "living room": -0.35}
# Private rooms are not corridors: a plan whose tree routes through one more than this is redrawn.
MAX_DOORS = {"bedroom": 2, "bathroom": 2, "office": 2}
_PAIR_PENALTY = {
    ("bathroom", "kitchen"): 1.2,
    ("bathroom", "dining room"): 1.0,
    ("bathroom", "bathroom"): 2.0,
    ("bathroom", "office"): 0.6,
    ("bathroom", "living room"): 0.5,
    ("dining room", "kitchen"): -0.5,
    ("bedroom", "bedroom"): 0.6,
    ("bedroom", "office"): 0.6,
}


def shared_walls(rects: list[Rect], min_length: float) -> list[tuple[int, int, str, float, float, float]]:
    """Pairs of rooms sharing at least ``min_length`` of wall: (i, j, axis, coord, lo, hi)."""
    eps = PLAN_EPS_M
    edges = []
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            a, b = rects[i], rects[j]
            for axis, coord_hit, lo, hi in (
                ("x", abs(a.y1 - b.y0) < eps or abs(b.y1 - a.y0) < eps, max(a.x0, b.x0), min(a.x1, b.x1)),
                ("y", abs(a.x1 - b.x0) < eps or abs(b.x1 - a.x0) < eps, max(a.y0, b.y0), min(a.y1, b.y1)),
            ):
                if coord_hit and hi - lo >= min_length - eps:
                    if axis == "x":
                        coord = a.y1 if abs(a.y1 - b.y0) < eps else a.y0
                    else:
                        coord = a.x1 if abs(a.x1 - b.x0) < eps else a.x0
                    edges.append((i, j, axis, coord, lo, hi))
    return edges


def _door_weight(rng: np.random.Generator, ta: str, tb: str) -> float:
    w = float(rng.random()) + _HUB_BONUS.get(ta, 0.0) + _HUB_BONUS.get(tb, 0.0)
    return w + _PAIR_PENALTY.get((ta, tb), _PAIR_PENALTY.get((tb, ta), 0.0))


def place_doors(
    rng: np.random.Generator, types: list[str], rects: list[Rect], cfg: HouseConfig, strict: bool = True
) -> list[PlanDoor] | None:
    """Spanning tree plus extra loops over the shared walls; None if not all rooms connect.

    ``strict`` also refuses trees that route through private rooms (see :data:`MAX_DOORS`).
    """
    margin = cfg.door_corner_margin_m + cfg.wall_thickness_m / 2 + cfg.door_frame_width_m
    edges = shared_walls(rects, cfg.door_width_range_m[0] + 2 * margin)
    weights = [_door_weight(rng, types[e[0]], types[e[1]]) for e in edges]
    parent = list(range(len(rects)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    chosen = []
    rest = []
    for k in np.argsort(np.array(weights), kind="stable"):
        i, j = edges[int(k)][:2]
        if find(i) != find(j):
            parent[find(i)] = find(j)
            chosen.append(int(k))
        else:
            rest.append(int(k))
    if len({find(i) for i in range(len(rects))}) != 1:
        return None
    degree = np.bincount([v for k in chosen for v in edges[k][:2]], minlength=len(rects))
    if strict and any(degree[i] > MAX_DOORS.get(t, len(rects)) for i, t in enumerate(types)):
        return None
    for k in sorted(rest):
        i, j = edges[k][:2]
        room_full = any(degree[v] >= MAX_DOORS.get(types[v], len(rects)) for v in (i, j))
        if "bathroom" not in (types[i], types[j]) and not room_full and rng.random() < cfg.extra_loop_probability:
            chosen.append(k)
            degree[i] += 1
            degree[j] += 1
    return [_doorway(rng, edges[k], margin, cfg) for k in sorted(chosen)]


def _doorway(rng: np.random.Generator, edge: tuple[int, int, str, float, float, float], margin: float,
             cfg: HouseConfig) -> PlanDoor:
    """A door of random width at a random place along the shared wall ``edge``, ``margin`` from its ends."""
    i, j, axis, coord, lo, hi = edge
    width = (
        np.floor(
            rng.uniform(cfg.door_width_range_m[0], min(cfg.door_width_range_m[1], hi - lo - 2 * margin)) / GRID_M
            + 1e-9
        )
        * GRID_M
    )
    width = max(width, cfg.door_width_range_m[0])
    c_lo, c_hi = lo + margin + width / 2, hi - margin - width / 2
    c = float(np.clip(snap(rng.uniform(c_lo, c_hi)), c_lo, c_hi))
    center = (c, coord) if axis == "x" else (coord, c)
    return PlanDoor(rooms=(i, j), center=(float(center[0]), float(center[1])), width=float(width), axis=axis)
