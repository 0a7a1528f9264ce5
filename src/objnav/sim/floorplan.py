"""Floor plans: typed rectangular rooms from recursive subdivision, joined by doors.

The interior boundary is a rectangle or an L (two rectangles). Room areas are drawn per
room type, and each rectangle is split recursively along its longer side in the ratio of
the areas on either side (a binary treemap), so every room gets roughly its area with a
sane aspect ratio. A house with a hallway gets a corridor strip across its long side.
Doors are a random spanning tree over rooms that share enough wall, plus a few loops.
All coordinates sit on a 5 cm grid, and all randomness comes from the caller's ``rng``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

ROOM_TYPES: tuple[str, ...] = ("bedroom", "bathroom", "kitchen", "living room", "dining room", "office", "hallway")
ROOM_AREA_RANGE_M2: dict[str, tuple[float, float]] = {
    "bedroom": (10.0, 20.0),
    "bathroom": (4.0, 9.0),
    "kitchen": (9.0, 18.0),
    "living room": (18.0, 36.0),
    "dining room": (10.0, 18.0),
    "office": (8.0, 14.0),
    "hallway": (5.0, 12.0),  # corridors take their area from the plan's width
}
ROOM_MIN_SIDE_M: dict[str, float] = {
    "bedroom": 2.6,
    "bathroom": 1.7,
    "kitchen": 2.4,
    "living room": 3.0,
    "dining room": 2.8,
    "office": 2.3,
    "hallway": 1.1,
}
MAX_ASPECT = 2.6
LARGE_HOME_MIN_ROOMS = 8
SPACIOUSNESS_RANGE = (1.0, 1.45)  # some homes have bigger rooms than others (bathrooms excepted)  # rooms longer than this look like corridors
HALLWAY_WIDTH_RANGE_M = (1.1, 1.5)
# Extra rooms beyond the core ones, with draw weights and a cap per house.
EXTRA_ROOMS: tuple[tuple[str, float, int], ...] = (
    ("bedroom", 0.4, 5),
    ("bathroom", 0.18, 3),
    ("dining room", 0.16, 1),
    ("office", 0.16, 2),
)
ROOM_COUNT_MODE = 5.5  # room counts are drawn around this (ProcTHOR houses are small-ish)
ROOM_COUNT_SPREAD = 2.2
GRID_M = 0.05
ALIGN_M = 0.3  # walls closer than this are merged into one
LAYOUT_ATTEMPTS = 200
ATTEMPTS_PER_ROOM_COUNT = 40  # after this many failures, drop one extra room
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


def _snap(v: float) -> float:
    return round(v / GRID_M) * GRID_M


def choose_room_types(rng: np.random.Generator, n: int) -> list[str]:
    """Core rooms first (living room, bedroom, bathroom, kitchen), then weighted extras."""
    core = ["living room", "bedroom", "bathroom", "kitchen"]
    types = core[: max(1, min(n, len(core)))]
    if n == 3 and rng.random() < 0.3:  # a studio-ish flat: kitchen instead of the bedroom
        types = ["living room", "kitchen", "bathroom"]
    names = [e[0] for e in EXTRA_ROOMS]
    weights = np.array([e[1] for e in EXTRA_ROOMS])
    caps = {e[0]: e[2] for e in EXTRA_ROOMS}
    while len(types) < n:
        ok = np.array([types.count(nm) < caps[nm] for nm in names], dtype=bool)
        p = np.where(ok, weights, 0.0)
        types.append(names[int(rng.choice(len(names), p=p / p.sum()))])
    return types


def sample_room_count(rng: np.random.Generator, cfg: HouseConfig) -> int:
    counts = np.arange(cfg.min_rooms, cfg.max_rooms + 1)
    w = np.exp(-0.5 * ((counts - ROOM_COUNT_MODE) / ROOM_COUNT_SPREAD) ** 2)
    return int(counts[rng.choice(len(counts), p=w / w.sum())])


def _subdivide(rng: np.random.Generator, rect: Rect, items: list[tuple[int, float]], out: dict[int, Rect]) -> None:
    """Binary treemap: split ``rect`` among ``items`` (room index, area) recursively."""
    if len(items) == 1:
        out[items[0][0]] = rect
        return
    areas = np.array([a for _, a in items])
    prefix = np.cumsum(areas)[:-1] / areas.sum()
    order = np.argsort(np.abs(prefix - 0.5), kind="stable")
    k = int(order[int(rng.integers(min(2, len(order))))]) + 1
    frac = float(prefix[k - 1])
    along_x = rect.width > rect.depth * 1.1 or (rect.width * 1.1 >= rect.depth and rng.random() < 0.5)
    if along_x:
        cut = rect.x0 + _snap(frac * rect.width)
        first, second = Rect(rect.x0, rect.y0, cut, rect.y1), Rect(cut, rect.y0, rect.x1, rect.y1)
    else:
        cut = rect.y0 + _snap(frac * rect.depth)
        first, second = Rect(rect.x0, rect.y0, rect.x1, cut), Rect(rect.x0, cut, rect.x1, rect.y1)
    if first.area <= 0 or second.area <= 0:
        raise _LayoutFailed
    _subdivide(rng, first, items[:k], out)
    _subdivide(rng, second, items[k:], out)


class _LayoutFailed(Exception):
    """This draw gave a degenerate plan; the caller draws again."""


def _rect_for_area(rng: np.random.Generator, area: float, aspect_range: tuple[float, float]) -> tuple[float, float]:
    r = rng.uniform(*aspect_range)
    w = max(_snap(np.sqrt(area * r)), GRID_M * 20)
    return w, max(_snap(area / w), GRID_M * 20)


def _layout(rng: np.random.Generator, types: list[str], areas: list[float], cfg: HouseConfig) -> tuple[list[Rect], str]:
    """Place the rooms: optional L wing, optional hallway strip, treemaps for the rest."""
    n = len(types)
    order = [int(i) for i in rng.permutation(n)]
    hall = types.index("hallway") if "hallway" in types else None
    rest = [i for i in order if i != hall]
    shape = "L" if len(rest) >= 4 and rng.random() < cfg.l_shape_probability else "rectangle"
    wing: list[int] = []
    if shape == "L":
        target = sum(areas[i] for i in rest) * rng.uniform(0.25, 0.45)
        while rest and sum(areas[i] for i in wing) < target and len(rest) > 2:
            wing.append(rest.pop())
    out: dict[int, Rect] = {}
    main_area = sum(areas[i] for i in rest)
    if hall is None:
        w, h = _rect_for_area(rng, main_area, (1.0, 1.6))
        _subdivide(rng, Rect(0.0, 0.0, w, h), [(i, areas[i]) for i in rest], out)
    else:
        hw = _snap(rng.uniform(*HALLWAY_WIDTH_RANGE_M))
        w, _ = _rect_for_area(rng, main_area, (1.4, 2.2))
        split = max(1, len(rest) // 2)
        rows = [rest[:split], rest[split:]]
        y = 0.0
        for row_i, row in enumerate(rows):
            depth = _snap(sum(areas[i] for i in row) / w)
            if depth <= 0:
                raise _LayoutFailed
            _subdivide(rng, Rect(0.0, y, w, y + depth), [(i, areas[i]) for i in row], out)
            y += depth
            if row_i == 0:
                out[hall] = Rect(0.0, y, w, y + hw)
                y += hw
        h = y
    if wing:
        ww = _snap(w * rng.uniform(0.4, 0.7))
        wh = _snap(sum(areas[i] for i in wing) / ww)
        if wh < 2.0:
            raise _LayoutFailed
        _subdivide(rng, Rect(0.0, h, ww, h + wh), [(i, areas[i]) for i in wing], out)
    rects = [out[i] for i in range(n)]
    return _symmetry(rng, _aligned(rects)), shape


def _symmetry(rng: np.random.Generator, rects: list[Rect]) -> list[Rect]:
    """Random mirror / transpose of the whole plan, so L wings and corridors face any way."""
    xmax = max(r.x1 for r in rects)
    ymax = max(r.y1 for r in rects)
    flip_x, flip_y, transpose = (bool(v) for v in rng.integers(0, 2, size=3))
    res = []
    for r in rects:
        x0, x1 = (xmax - r.x1, xmax - r.x0) if flip_x else (r.x0, r.x1)
        y0, y1 = (ymax - r.y1, ymax - r.y0) if flip_y else (r.y0, r.y1)
        if transpose:
            x0, y0, x1, y1 = y0, x0, y1, x1
        res.append(Rect(round(x0, 6), round(y0, 6), round(x1, 6), round(y1, 6)))
    return res


def _align(values: list[float]) -> dict[float, float]:
    """Map nearly equal wall coordinates onto one (monotone, so rooms still tile the plan).

    Independent splits in different branches of the treemap leave walls a few centimetres
    apart, which would make ugly slivers of wall; the outline's extremes never move.
    """
    uniq = sorted(set(values))
    clusters: list[list[float]] = [[uniq[0]]]
    for v in uniq[1:]:
        if v - clusters[-1][-1] < ALIGN_M and v - clusters[-1][0] < ALIGN_M:
            clusters[-1].append(v)
        else:
            clusters.append([v])
    lo, hi = uniq[0], uniq[-1]
    out = {}
    for c in clusters:
        rep = lo if lo in c else (hi if hi in c else _snap(sum(c) / len(c)))
        out.update({v: rep for v in c})
    return out


def _aligned(rects: list[Rect]) -> list[Rect]:
    xs = _align([v for r in rects for v in (r.x0, r.x1)])
    ys = _align([v for r in rects for v in (r.y0, r.y1)])
    return [Rect(xs[r.x0], ys[r.y0], xs[r.x1], ys[r.y1]) for r in rects]


def _rooms_ok(types: list[str], rects: list[Rect]) -> bool:
    for t, r in zip(types, rects):
        short, long = min(r.width, r.depth), max(r.width, r.depth)
        if short < ROOM_MIN_SIDE_M[t] - 1e-6:
            return False
        if t != "hallway" and long / short > MAX_ASPECT:
            return False
    return True


def shared_walls(rects: list[Rect], min_length: float) -> list[tuple[int, int, str, float, float, float]]:
    """Pairs of rooms sharing at least ``min_length`` of wall: (i, j, axis, coord, lo, hi)."""
    eps = 1e-6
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


def _doors(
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
    doors = []
    for k in sorted(chosen):
        i, j, axis, coord, lo, hi = edges[k]
        width = (
            np.floor(
                rng.uniform(cfg.door_width_range_m[0], min(cfg.door_width_range_m[1], hi - lo - 2 * margin)) / GRID_M
                + 1e-9
            )
            * GRID_M
        )
        width = max(width, cfg.door_width_range_m[0])
        c_lo, c_hi = lo + margin + width / 2, hi - margin - width / 2
        c = float(np.clip(_snap(rng.uniform(c_lo, c_hi)), c_lo, c_hi))
        center = (c, coord) if axis == "x" else (coord, c)
        doors.append(PlanDoor(rooms=(i, j), center=(float(center[0]), float(center[1])), width=float(width), axis=axis))
    return doors


def _sample_areas(rng: np.random.Generator, types: list[str], cfg: HouseConfig, large: bool = False) -> list[float]:
    """Room areas: per-type draws, a house-wide spaciousness, then clipped to the config's range."""
    spacious = float(rng.uniform(*SPACIOUSNESS_RANGE))
    areas = [float(rng.uniform(*ROOM_AREA_RANGE_M2[t])) for t in types]
    lo, hi = cfg.interior_area_range_m2
    total = sum(areas)
    target = float(np.clip(total * spacious, lo, hi))
    if large:  # the tail of larger homes
        target = float(rng.uniform(*cfg.large_home_area_range_m2))
    scale = target / total
    # Growing a small house: bathrooms stay small, the other rooms take the area.
    # (in a large home they grow a little too, or they end up as slivers beside big rooms).
    if scale > 1.0:
        bath = float(np.sqrt(scale)) if large else 1.0
        fixed = sum(a * bath for a, t in zip(areas, types) if t == "bathroom")
        grow = (total * scale - fixed) / max(total - fixed / bath, 1e-9)
        return [a * bath if t == "bathroom" else a * grow for a, t in zip(areas, types)]
    return [a * scale for a in areas]


def generate_floorplan(rng: np.random.Generator, cfg: HouseConfig) -> FloorPlan:
    """Draw room types, areas and a layout until the rooms are plausible and all connect."""
    large = rng.random() < cfg.large_home_probability  # large homes have more rooms, not only bigger ones
    n = int(rng.integers(min(LARGE_HOME_MIN_ROOMS, cfg.max_rooms), cfg.max_rooms + 1)) if large else sample_room_count(rng, cfg)
    types = choose_room_types(rng, n)
    if n >= 6 and rng.random() < cfg.hallway_probability:
        types[-1] = "hallway"
    for attempt in range(LAYOUT_ATTEMPTS):
        if attempt and attempt % ATTEMPTS_PER_ROOM_COUNT == 0:
            if len(types) > cfg.min_rooms:
                types = types[:-1]
            elif len(types) >= 6 and "hallway" not in types:  # a fixed count: a corridor helps
                types[-1] = "hallway"
        areas = _sample_areas(rng, types, cfg, large)
        try:
            rects, shape = _layout(rng, types, areas, cfg)
        except _LayoutFailed:
            continue
        if not _rooms_ok(types, rects):
            continue
        doors = _doors(rng, types, rects, cfg, strict=attempt < LAYOUT_ATTEMPTS // 2)
        if doors is not None:
            return FloorPlan(room_types=list(types), rects=rects, doors=doors, shape=shape)
    raise RuntimeError(f"no valid floor plan after {LAYOUT_ATTEMPTS} draws (room types {types})")
