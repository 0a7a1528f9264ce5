"""Rasterising triangle soups onto a 2-D grid (for the navigable grid), vectorised.

Grid convention (as :class:`objnav.sim.navgrid.NavGrid`): cell (row, col) covers
x in [ox + col*c, ox + (col+1)*c), y in [oy + row*c, oy + (row+1)*c).

Two rasterisers:

- :func:`floor_cells`: cells whose *centre* lies under a triangle (a floor's outline is
  kept where it is; no growth);
- :func:`band_cells`: cells touched by the part of any triangle lying in a height band
  (obstacles). The part's 2-D outline is sampled at spacing below a quarter cell (so a
  vertical wall, whose projection is a segment, marks every cell it crosses except corner
  clips shorter than that spacing) and cells whose centre lies inside a non-vertical part
  are filled, so a table top marks its whole footprint.
"""

from __future__ import annotations

import numpy as np

EDGE_SAMPLES_PER_CELL = 4
CANDIDATES_PER_CHUNK = 1 << 21  # bounds the temporary arrays of the centre test
INSIDE_EPS = 1e-9
MIN_AREA_CELLS = 1e-6  # projected triangles smaller than this (in cells^2) count as vertical


class Grid:
    """Origin (x, y) of cell (0, 0)'s lower-left corner, cell size and (rows, cols)."""

    def __init__(self, origin: tuple[float, float], cell: float, shape: tuple[int, int]) -> None:
        self.origin = np.asarray(origin, dtype=np.float64)
        self.cell = float(cell)
        self.shape = shape

    def mark_points(self, mask: np.ndarray, pts: np.ndarray) -> None:
        """Set the cells containing 2-D points ``pts`` (N, 2); points outside are dropped."""
        ij = np.floor((pts - self.origin) / self.cell).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[0])
        mask[ij[ok, 1], ij[ok, 0]] = True


def _centres_in_triangles(grid: Grid, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, z) of every cell centre inside a triangle's x-y projection.

    ``tri`` is (N, 3, 3); z is the triangle's height above that centre. Triangles with
    (almost) no projected area are skipped: :func:`band_cells` covers them by their edges.
    """
    c, (ox, oy) = grid.cell, grid.origin
    xy = tri[:, :, :2]
    area2 = (xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1]) - (xy[:, 1, 1] - xy[:, 0, 1]) * (xy[:, 2, 0] - xy[:, 0, 0])
    keep = np.abs(area2) > MIN_AREA_CELLS * c * c
    tri, xy, area2 = tri[keep], xy[keep], area2[keep]
    lo, hi = xy.min(axis=1), xy.max(axis=1)
    j0 = np.clip(np.ceil((lo[:, 0] - ox) / c - 0.5), 0, grid.shape[1]).astype(np.int64)
    j1 = np.clip(np.floor((hi[:, 0] - ox) / c - 0.5), -1, grid.shape[1] - 1).astype(np.int64)
    i0 = np.clip(np.ceil((lo[:, 1] - oy) / c - 0.5), 0, grid.shape[0]).astype(np.int64)
    i1 = np.clip(np.floor((hi[:, 1] - oy) / c - 0.5), -1, grid.shape[0] - 1).astype(np.int64)
    nx, ny = np.maximum(j1 - j0 + 1, 0), np.maximum(i1 - i0 + 1, 0)
    counts = nx * ny
    out_r, out_c, out_z = [], [], []
    ends = np.cumsum(counts)
    start = 0
    while start < len(counts):
        # take triangles until the chunk holds about CANDIDATES_PER_CHUNK centres
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + CANDIDATES_PER_CHUNK, side="right")), start + 1)
        sl = slice(start, stop)
        n = counts[sl]
        t = np.repeat(np.arange(start, stop), n)
        if len(t):
            local = np.arange(len(t)) - np.repeat(np.cumsum(n) - n, n)
            col = j0[t] + local % nx[t]
            row = i0[t] + local // nx[t]
            px, py = ox + (col + 0.5) * c, oy + (row + 0.5) * c
            a, b, d = xy[t, 0], xy[t, 1], xy[t, 2]
            # barycentric weights via edge functions, sign-normalised by the doubled area
            w0 = ((b[:, 0] - px) * (d[:, 1] - py) - (b[:, 1] - py) * (d[:, 0] - px)) / area2[t]
            w1 = ((d[:, 0] - px) * (a[:, 1] - py) - (d[:, 1] - py) * (a[:, 0] - px)) / area2[t]
            w2 = 1.0 - w0 - w1
            inside = (w0 >= -INSIDE_EPS) & (w1 >= -INSIDE_EPS) & (w2 >= -INSIDE_EPS)
            z = w0 * tri[t, 0, 2] + w1 * tri[t, 1, 2] + w2 * tri[t, 2, 2]
            out_r.append(row[inside])
            out_c.append(col[inside])
            out_z.append(z[inside])
        start = stop
    if not out_r:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    return np.concatenate(out_r), np.concatenate(out_c), np.concatenate(out_z)


def floor_cells(grid: Grid, tri: np.ndarray) -> np.ndarray:
    """(H, W) bool: cells whose centre lies in the x-y projection of any triangle."""
    mask = np.zeros(grid.shape, dtype=bool)
    rows, cols, _ = _centres_in_triangles(grid, tri)
    mask[rows, cols] = True
    return mask


def _sample_segments(p: np.ndarray, q: np.ndarray, spacing: float) -> np.ndarray:
    """Points (M, 2) along 2-D segments p->q (N, 2) at most ``spacing`` apart, ends included."""
    if len(p) == 0:
        return np.zeros((0, 2))
    n = np.ceil(np.linalg.norm(q - p, axis=1) / spacing).astype(np.int64) + 1
    s = np.repeat(np.arange(len(p)), n)
    k = np.arange(len(s)) - np.repeat(np.cumsum(n) - n, n)
    t = (k / np.maximum(n[s] - 1, 1))[:, None]
    return p[s] + t * (q[s] - p[s])


def band_cells(grid: Grid, tri: np.ndarray, z_lo: float, z_hi: float) -> np.ndarray:
    """(H, W) bool: cells touched by the parts of triangles (N, 3, 3) with z in [z_lo, z_hi]."""
    mask = np.zeros(grid.shape, dtype=bool)
    z = tri[:, :, 2]
    tri = tri[(z.max(axis=1) >= z_lo) & (z.min(axis=1) <= z_hi)]
    if len(tri) == 0:
        return mask
    spacing = grid.cell / EDGE_SAMPLES_PER_CELL
    seg_p, seg_q = [], []
    # 1. each edge, clipped to the band
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = tri[:, i], tri[:, j]
        dz = b[:, 2] - a[:, 2]
        flat = np.abs(dz) < 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            t_lo = np.where(flat, -np.inf, (z_lo - a[:, 2]) / dz)
            t_hi = np.where(flat, np.inf, (z_hi - a[:, 2]) / dz)
        t0 = np.maximum(0.0, np.minimum(t_lo, t_hi))
        t1 = np.minimum(1.0, np.maximum(t_lo, t_hi))
        ok = np.where(flat, (a[:, 2] >= z_lo) & (a[:, 2] <= z_hi), t0 <= t1)
        d = (b - a)[ok, :2]
        seg_p.append(a[ok, :2] + t0[ok, None] * d)
        seg_q.append(a[ok, :2] + t1[ok, None] * d)
    # 2. where each band plane cuts the triangle (closes the outline of vertical walls)
    for level in (z_lo, z_hi):
        pts, valid = [], []
        for i, j in ((0, 1), (1, 2), (2, 0)):
            a, b = tri[:, i], tri[:, j]
            dz = b[:, 2] - a[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (level - a[:, 2]) / dz
            ok = (np.abs(dz) >= 1e-12) & (t >= 0.0) & (t <= 1.0)
            valid.append(ok)
            pts.append(a[:, :2] + np.where(ok, t, 0.0)[:, None] * (b - a)[:, :2])
        for i, j in ((0, 1), (1, 2), (0, 2)):
            ok = valid[i] & valid[j]
            seg_p.append(pts[i][ok])
            seg_q.append(pts[j][ok])
    grid.mark_points(mask, _sample_segments(np.concatenate(seg_p), np.concatenate(seg_q), spacing))
    # 3. interiors of non-vertical parts
    rows, cols, zc = _centres_in_triangles(grid, tri)
    ok = (zc >= z_lo) & (zc <= z_hi)
    mask[rows[ok], cols[ok]] = True
    return mask
