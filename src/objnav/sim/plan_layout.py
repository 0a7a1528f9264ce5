"""Room subdivision: rooms of given areas placed as rectangles that tile the house outline.

The interior boundary is a rectangle or an L (two rectangles). Each rectangle is split
recursively along its longer side in the ratio of the areas on either side (a binary
treemap), so every room gets roughly its area with a sane aspect ratio. A house with a
hallway gets a corridor strip across its long side. Nearly equal walls are merged and the
whole plan is mirrored or transposed at random. All randomness comes from the caller's ``rng``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from objnav.sim.plan_geometry import GRID_M, PLAN_ROUND_DIGITS, Rect, snap

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

HALLWAY_WIDTH_RANGE_M = (1.1, 1.5)
ALIGN_M = 0.3  # walls closer than this are merged into one
SPLIT_ASPECT = 1.1  # a rectangle longer than this times its other side is cut across it; squarer: either way
MIN_OUTLINE_SIDE_M = GRID_M * 20  # 1.0 m (exactly): the main block's sides, however small its area
OUTLINE_ASPECT_RANGE = (1.0, 1.6)  # width / depth of a plan without a hallway: homes are squarish
HALLWAY_OUTLINE_ASPECT_RANGE = (1.4, 2.2)  # with a hallway: longer, rooms on both sides of the corridor
L_WING_AREA_FRACTION_RANGE = (0.25, 0.45)  # share of the room area that goes into an L's wing
L_WING_WIDTH_FRACTION_RANGE = (0.4, 0.7)  # an L's wing spans this share of the main block's width
MIN_L_WING_DEPTH_M = 2.0  # a shallower wing cannot hold a room; the draw is redone


class LayoutFailed(Exception):
    """This draw gave a degenerate plan; the caller draws again."""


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
    wide, squarish = rect.width > rect.depth * SPLIT_ASPECT, rect.width * SPLIT_ASPECT >= rect.depth
    along_x = wide or (squarish and rng.random() < 0.5)
    if along_x:
        cut = rect.x0 + snap(frac * rect.width)
        first, second = Rect(rect.x0, rect.y0, cut, rect.y1), Rect(cut, rect.y0, rect.x1, rect.y1)
    else:
        cut = rect.y0 + snap(frac * rect.depth)
        first, second = Rect(rect.x0, rect.y0, rect.x1, cut), Rect(rect.x0, cut, rect.x1, rect.y1)
    if first.area <= 0 or second.area <= 0:
        raise LayoutFailed
    _subdivide(rng, first, items[:k], out)
    _subdivide(rng, second, items[k:], out)


def _rect_for_area(rng: np.random.Generator, area: float, aspect_range: tuple[float, float]) -> tuple[float, float]:
    r = rng.uniform(*aspect_range)
    w = max(snap(np.sqrt(area * r)), MIN_OUTLINE_SIDE_M)
    return w, max(snap(area / w), MIN_OUTLINE_SIDE_M)


def layout_rooms(rng: np.random.Generator, types: list[str], areas: list[float],
                 cfg: HouseConfig) -> tuple[list[Rect], str]:
    """Place the rooms: optional L wing, optional hallway strip, treemaps for the rest.

    Returns the rooms' rectangles (in the order of ``types``) and the outline's shape
    ("rectangle" or "L"); raises :class:`LayoutFailed` for a degenerate draw.
    """
    n = len(types)
    order = [int(i) for i in rng.permutation(n)]
    hall = types.index("hallway") if "hallway" in types else None
    rest = [i for i in order if i != hall]
    shape = "L" if len(rest) >= 4 and rng.random() < cfg.l_shape_probability else "rectangle"
    wing: list[int] = []
    if shape == "L":
        target = sum(areas[i] for i in rest) * rng.uniform(*L_WING_AREA_FRACTION_RANGE)
        while rest and sum(areas[i] for i in wing) < target and len(rest) > 2:
            wing.append(rest.pop())
    out: dict[int, Rect] = {}
    main_area = sum(areas[i] for i in rest)
    if hall is None:
        w, h = _rect_for_area(rng, main_area, OUTLINE_ASPECT_RANGE)
        _subdivide(rng, Rect(0.0, 0.0, w, h), [(i, areas[i]) for i in rest], out)
    else:
        hw = snap(rng.uniform(*HALLWAY_WIDTH_RANGE_M))
        w, _ = _rect_for_area(rng, main_area, HALLWAY_OUTLINE_ASPECT_RANGE)
        split = max(1, len(rest) // 2)
        rows = [rest[:split], rest[split:]]
        y = 0.0
        for row_i, row in enumerate(rows):
            depth = snap(sum(areas[i] for i in row) / w)
            if depth <= 0:
                raise LayoutFailed
            _subdivide(rng, Rect(0.0, y, w, y + depth), [(i, areas[i]) for i in row], out)
            y += depth
            if row_i == 0:
                out[hall] = Rect(0.0, y, w, y + hw)
                y += hw
        h = y
    if wing:
        ww = snap(w * rng.uniform(*L_WING_WIDTH_FRACTION_RANGE))
        wh = snap(sum(areas[i] for i in wing) / ww)
        if wh < MIN_L_WING_DEPTH_M:
            raise LayoutFailed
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
        res.append(Rect(*(round(v, PLAN_ROUND_DIGITS) for v in (x0, y0, x1, y1))))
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
        rep = lo if lo in c else (hi if hi in c else snap(sum(c) / len(c)))
        out.update({v: rep for v in c})
    return out


def _aligned(rects: list[Rect]) -> list[Rect]:
    xs = _align([v for r in rects for v in (r.x0, r.x1)])
    ys = _align([v for r in rects for v in (r.y0, r.y1)])
    return [Rect(xs[r.x0], ys[r.y0], xs[r.x1], ys[r.y1]) for r in rects]
