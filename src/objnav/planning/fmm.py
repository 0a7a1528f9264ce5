"""Fast Marching distance fields on a window of the map, obstacle dilation, field reuse.

Fast marching on a 480x480 map costs about 47 ms here, 13 ms on 240x240: recomputing the
whole map every step would dominate an episode. So fields are computed on a :class:`Window`
around the agent and the goal, and a :class:`CachedField` is re-used while nothing that can
change the agent's next step has changed (:func:`field_still_valid`).

Grid convention: arrays are indexed [row, col], col increasing with +x, row with +y. A
continuous position (row, col) is in cell units: cell (i, j) spans [i, i+1) x [j, j+1), its
centre is (i + 0.5, j + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.ma as ma
import skfmm
from scipy import ndimage

# Cells whose field value is finite are reachable; everything else reads +inf.
UNREACHABLE = np.inf


def dilation_radius_cells(agent_radius_m: float, cell_m: float) -> int:
    """Cells to dilate obstacles by so that a free cell's centre clears the agent's body.

    Rounds up: 0.18 m at 5 cm gives 4 cells, so a free cell centre is at least 5 cell
    centres (0.25 m) from an obstacle cell centre, i.e. >= 0.225 m from its edge.
    """
    return max(0, int(np.ceil(agent_radius_m / cell_m - 1e-6)))


def disk(radius: int) -> np.ndarray:
    """(2r+1, 2r+1) bool disk: offsets (dy, dx) with dy^2 + dx^2 <= r^2."""
    dy, dx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    return dy * dy + dx * dx <= radius * radius


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Binary dilation by :func:`disk` (radius) without ``binary_dilation``'s cost.

    The disk is a union of horizontal segments, one per row offset; each distinct segment
    half-width is one 1-D maximum filter, then the rows are OR-ed in shifted. Outside the
    array counts as empty. About 4x faster than ``scipy.ndimage.binary_dilation``.
    """
    mask = np.asarray(mask, dtype=bool)
    if radius <= 0 or not mask.any():
        return mask.copy()
    height = mask.shape[0]
    out = np.zeros_like(mask)
    by_width: dict[int, np.ndarray] = {}
    for dy in range(-radius, radius + 1):
        if abs(dy) >= height:
            continue  # that row of the disk falls outside the array
        half = int(np.floor(np.sqrt(radius * radius - dy * dy) + 1e-9))
        if half not in by_width:
            if half == 0:
                by_width[half] = mask
            else:
                filtered = ndimage.maximum_filter1d(mask.view(np.uint8), 2 * half + 1, axis=1, mode="constant")
                by_width[half] = filtered.view(bool)
        rows = by_width[half]
        if dy >= 0:
            out[dy:] |= rows[: height - dy]
        else:
            out[: height + dy] |= rows[-dy:]
    return out


def distance_field(traversable: np.ndarray, goal: np.ndarray, cell_m: float, order: int = 2) -> np.ndarray:
    """Geodesic distance (metres) from every cell to the nearest goal cell, via scikit-fmm.

    ``traversable`` masks the march; goal cells are made traversable (they are the zero
    level set). Blocked cells and cells not connected to a goal read +inf. With no goal
    cell at all everything is +inf.
    """
    goal = np.asarray(goal, dtype=bool)
    out = np.full(goal.shape, UNREACHABLE)
    if not goal.any():
        return out
    free = np.asarray(traversable, dtype=bool) | goal
    phi = ma.masked_array(np.where(goal, 0.0, 1.0), mask=~free)
    dist = skfmm.distance(phi, dx=cell_m, order=order)
    values = ma.filled(dist, UNREACHABLE)
    values[~free] = UNREACHABLE
    return values


@dataclass(frozen=True)
class Window:
    """A half-open box [r0, r1) x [c0, c1) of the map."""

    r0: int
    r1: int
    c0: int
    c1: int

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.r0, self.r1), slice(self.c0, self.c1)

    @property
    def shape(self) -> tuple[int, int]:
        return self.r1 - self.r0, self.c1 - self.c0

    def contains(self, rc: np.ndarray | tuple[float, float], margin: float = 0.0) -> bool:
        """Whether the continuous point lies at least ``margin`` cells inside (half-open box)."""
        r, c = float(rc[0]), float(rc[1])
        return self.r0 + margin <= r < self.r1 - margin and self.c0 + margin <= c < self.c1 - margin

    def contains_box(self, box: "Window") -> bool:
        return self.r0 <= box.r0 and box.r1 <= self.r1 and self.c0 <= box.c0 and box.c1 <= self.c1


def full_window(shape: tuple[int, int]) -> Window:
    return Window(0, shape[0], 0, shape[1])


def bounding_box(mask: np.ndarray) -> Window | None:
    """Smallest window holding every True cell, or None when there is none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return Window(int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)


def window_around(
    shape: tuple[int, int], box: Window | None, agent_rc: np.ndarray, margin_cells: int
) -> Window:
    """The box of the goal cells and the agent's cell, grown by ``margin_cells``, clipped."""
    ar, ac = int(np.floor(agent_rc[0])), int(np.floor(agent_rc[1]))
    r0, r1, c0, c1 = ar, ar + 1, ac, ac + 1
    if box is not None:
        r0, r1, c0, c1 = min(r0, box.r0), max(r1, box.r1), min(c0, box.c0), max(c1, box.c1)
    return Window(
        max(0, r0 - margin_cells),
        min(shape[0], r1 + margin_cells),
        max(0, c0 - margin_cells),
        min(shape[1], c1 + margin_cells),
    )


class DilationCache:
    """The obstacle map dilated by one radius, updated only where the map changed.

    Mapping changes a few hundred cells a step; re-dilating just the box around them
    (grown by the radius) keeps the dilation exact at a fraction of the cost.
    """

    def __init__(self, radius: int) -> None:
        self.radius = radius
        self._raw: np.ndarray | None = None
        self._dilated: np.ndarray | None = None

    def get(self, obstacle: np.ndarray) -> np.ndarray:
        """The dilation of ``obstacle`` (do not modify the returned array)."""
        if self._raw is None or self._raw.shape != obstacle.shape:
            self._raw = obstacle.copy()
            self._dilated = dilate(obstacle, self.radius)
            return self._dilated
        assert self._dilated is not None
        box = bounding_box(obstacle != self._raw)
        if box is None:
            return self._dilated
        height, width = obstacle.shape
        r = self.radius
        # Output cells that can change, and the input cells they depend on.
        out = Window(max(0, box.r0 - r), min(height, box.r1 + r), max(0, box.c0 - r), min(width, box.c1 + r))
        src = Window(max(0, out.r0 - r), min(height, out.r1 + r), max(0, out.c0 - r), min(width, out.c1 + r))
        patch = dilate(obstacle[src.slices], r)
        self._dilated[out.slices] = patch[out.r0 - src.r0 : out.r1 - src.r0, out.c0 - src.c0 : out.c1 - src.c0]
        self._raw[box.slices] = obstacle[box.slices]
        return self._dilated


@dataclass
class CachedField:
    """A distance field on a window, with what it was computed from (to judge re-use)."""

    window: Window
    goal: np.ndarray  # (H, W) bool, the whole map's goal mask it was computed for
    traversable: np.ndarray  # window-shaped bool
    collision: np.ndarray  # window-shaped bool: the collision cells included
    field: np.ndarray  # window-shaped float metres, +inf unreachable
    cell_m: float
    # For a field computed on the whole map: the box of its path from the agent (plus a
    # margin), the window later recomputes for the same goal use instead of the whole map.
    path_window: Window | None = None
    on_detour: bool = False  # computed on such a detour window
    age: int = 0  # plan() calls it served since it was computed
    stale: int = 0  # of those, calls after an obstacle change the proof could not clear


def descent_box(fmm: np.ndarray, start: tuple[int, int], max_steps: int) -> Window:
    """Box of the steepest-descent path from ``start`` down ``fmm`` to its minimum (a goal).

    Follows the lowest of the 8 neighbours until none is lower: the route a detour takes,
    so a window around it holds the detour without marching the whole map again.
    """
    height, width = fmm.shape
    r, c = start
    r0, r1, c0, c1 = r, r + 1, c, c + 1
    for _ in range(max_steps):
        lo_r, lo_c = max(0, r - 1), max(0, c - 1)
        patch = fmm[lo_r : min(height, r + 2), lo_c : min(width, c + 2)]
        k = int(np.argmin(patch))
        nr, nc = lo_r + k // patch.shape[1], lo_c + k % patch.shape[1]
        if not patch.flat[k] < fmm[r, c]:
            break
        r, c = nr, nc
        r0, r1, c0, c1 = min(r0, r), max(r1, r + 1), min(c0, c), max(c1, c + 1)
    return Window(r0, r1, c0, c1)


def field_still_valid(
    cached: CachedField,
    traversable: np.ndarray,
    cand_rc: np.ndarray,
    agent_rc: np.ndarray,
    reach_cells: float,
    tolerance_cells: float,
) -> bool:
    """Whether re-using ``cached.field`` gives the same values at the candidate cells.

    ``traversable`` is the window's map now; ``cand_rc`` (N, 2) the integer window cells the
    next step may choose among, within ``reach_cells`` of ``agent_rc`` (window units). A
    cell that became traversable can shorten paths anywhere: recompute. A cell c that became
    blocked lies on no shortest path from a candidate n when field(c) + |n - c| > field(n)
    (triangle inequality): with |n - c| >= |agent - c| - reach and field(n) <= D (the
    candidates' largest finite value), it suffices that
    field(c) + |agent - c| > D + reach + tolerance (tolerance covers fast marching's error).
    If no candidate is reachable, blocking more cells cannot make one reachable.
    """
    base = cached.traversable
    if np.any(traversable & ~base):
        return False
    added = base & ~traversable
    if not added.any():
        return True
    values = cached.field[cand_rc[:, 0], cand_rc[:, 1]] if len(cand_rc) else np.empty(0)
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return True
    cell_m = cached.cell_m
    ceiling = float(finite.max()) / cell_m + reach_cells + tolerance_cells
    rows, cols = np.nonzero(added)
    via = cached.field[rows, cols] / cell_m + np.hypot(rows + 0.5 - agent_rc[0], cols + 0.5 - agent_rc[1])
    return bool(np.all(via > ceiling))
