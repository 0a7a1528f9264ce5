"""The navigable grid of a scene and geodesic distances on it (SPEC sections 1 and 2).

Derived from the mesh alone (never from the generator's bookkeeping), Recast-like:

- floor: cells whose centre lies under a horizontal triangle (|normal z| > 0.9, winding of
  scans is unreliable) lying within :data:`FLOOR_BAND_M` of the floor height;
- obstacle: cells touched by any geometry between floor + ``obstacle_min_height_m`` and
  floor + ``agent_height_m`` (see :mod:`objnav.sim.raster`);
- navigable: floor, not obstacle, and the cell centre farther than the agent radius from
  every obstacle cell centre and from the floor's edge. Obstacle cells over-cover the
  geometry by half a cell on average and centre-to-centre distances under-measure by
  the same, so the clearance to obstacles is unbiased; floor cells do not over-cover, so
  the clearance to the floor's edge is the distance transform minus half a cell;
- then the largest **4-connected** component (``keep="largest"``), 4 because the fast
  marching front only moves between edge-adjacent cells: every kept cell is reachable.

Geodesics: scikit-fmm (second order fast marching) over navigable cells, ``dx = cell_m``.
Distances are between cell centres: target cells read 0, an edge neighbour one cell.
The zero level set is placed on the edge neighbours of the targets (phi = Euclidean
distance to the nearest target centre minus one cell), which keeps the first-order start
error small: against straight-line distances in the open, mean +0.7 cm, worst +1.6 cm /
-0.7 cm, at most 2.5 % beyond 0.5 m (Dijkstra on an 8-connected grid errs up to 8 %); a
target of a few cells (a 0.1 m view-point disc) can read about 0.8 cm short at 0.9 m.
Around an eroded wall end (3-5 m paths, vs the taut-string length by hand) the grid path
is 1.2 to 4.6 cm longer (at most 1.3 %); the eroded edge itself is exact to half a cell.
Unreachable or non-navigable cells read ``np.inf``.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import skfmm
from scipy import ndimage

from objnav.embodiment import AGENT_HEIGHT_M, AGENT_RADIUS_M, OBSTACLE_MIN_HEIGHT_M
from objnav.sim.config import NAV_CELL_M
from objnav.sim.raster import Grid, band_cells, floor_cells
from objnav.sim.scene import Scene

# Bump when the rasterisation or erosion changes, so caches of grids can be invalidated.
ALGORITHM_VERSION = 1
FLOOR_BAND_M = 0.05
FLOOR_NORMAL_MIN_Z = 0.9
GRID_PAD_CELLS = 3  # non-floor border so the erosion sees the floor's edge
FOUR_CONNECTED = ndimage.generate_binary_structure(2, 1)
FIELD_CACHE_SIZE = 8
KEEP_MODES = ("largest", "all")


def navigable_from_masks(
    floor: np.ndarray, obstacle: np.ndarray, agent_radius_m: float, cell_m: float, keep: str = "largest"
) -> np.ndarray:
    """Erode free floor by the agent radius and keep the largest 4-connected component."""
    if keep not in KEEP_MODES:
        raise ValueError(f"keep must be one of {KEEP_MODES}, got {keep!r}")
    floor = np.asarray(floor, dtype=bool)
    obstacle = np.asarray(obstacle, dtype=bool)
    clear_obstacle = ndimage.distance_transform_edt(~obstacle) * cell_m
    clear_edge = (ndimage.distance_transform_edt(np.pad(floor, 1))[1:-1, 1:-1] - 0.5) * cell_m
    nav = floor & ~obstacle & (clear_obstacle > agent_radius_m) & (clear_edge > agent_radius_m)
    if keep == "largest" and nav.any():
        labels, n = ndimage.label(nav, structure=FOUR_CONNECTED)
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        sizes[0] = 0
        nav = labels == int(np.argmax(sizes))
    return nav


def _frozen(a: np.ndarray, dtype: Any, shape: tuple[int, ...] | None, name: str) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    if a.ndim != 2 or (shape is not None and a.shape != shape):
        raise ValueError(f"NavGrid.{name} must be a 2-D array of shape {shape}, got {a.shape}")
    a.flags.writeable = False  # caches (components, snapping, fields) rely on it
    return a


@dataclass(eq=False)
class NavGrid:
    """Navigable cells of one floor; row index = y, column index = x.

    ``origin`` is the world (x, y) of the lower-left corner of cell (0, 0); cell (r, c)
    spans x in [ox + c*cell_m, ox + (c+1)*cell_m) and likewise y with r. ``floor`` and
    ``obstacle`` are kept for pictures and debugging. Arrays are read-only.
    """

    navigable: np.ndarray
    origin: tuple[float, float]
    cell_m: float
    floor_height: float = 0.0
    floor: np.ndarray | None = None
    obstacle: np.ndarray | None = None
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.navigable = _frozen(self.navigable, bool, None, "navigable")
        shape = self.navigable.shape
        self.floor = _frozen(self.navigable if self.floor is None else self.floor, bool, shape, "floor")
        self.obstacle = _frozen(np.zeros(shape, bool) if self.obstacle is None else self.obstacle, bool, shape, "obstacle")
        self.origin = (float(self.origin[0]), float(self.origin[1]))
        if not self.cell_m > 0:
            raise ValueError(f"NavGrid.cell_m must be positive, got {self.cell_m}")
        self.cell_m = float(self.cell_m)
        self._cache["fields"] = OrderedDict()

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_arrays(
        cls,
        navigable: np.ndarray,
        origin: tuple[float, float] = (0.0, 0.0),
        cell_m: float = NAV_CELL_M,
        floor_height: float = 0.0,
        floor: np.ndarray | None = None,
        obstacle: np.ndarray | None = None,
    ) -> "NavGrid":
        """A grid from a ready navigable mask (tests, maps made elsewhere)."""
        return cls(navigable, origin, cell_m, floor_height, floor, obstacle)

    @classmethod
    def from_scene(
        cls,
        scene: Scene,
        agent_radius_m: float = AGENT_RADIUS_M,
        agent_height_m: float = AGENT_HEIGHT_M,
        cell_m: float = NAV_CELL_M,
        obstacle_min_height_m: float = OBSTACLE_MIN_HEIGHT_M,
        keep: str = "largest",
    ) -> "NavGrid":
        """Rasterise ``scene``'s mesh: floor band, obstacle band, erosion, one component."""
        if not 0.0 <= obstacle_min_height_m < agent_height_m:
            raise ValueError(f"need 0 <= obstacle_min_height_m ({obstacle_min_height_m}) < agent_height_m ({agent_height_m})")
        tri = scene.vertices.astype(np.float64)[scene.faces]
        fh = float(scene.floor_height)
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        normal = np.cross(e1, e2)
        norm = np.linalg.norm(normal, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            nz = np.abs(normal[:, 2]) / norm
        z = tri[:, :, 2]
        is_floor = (nz > FLOOR_NORMAL_MIN_Z) & (np.abs(z - fh) <= FLOOR_BAND_M).all(axis=1)
        if not is_floor.any():
            raise ValueError(
                f"scene '{scene.name}': no horizontal triangle within {FLOOR_BAND_M} m of floor_height {fh}; "
                "is the floor height (or the file's up axis) right?"
            )
        lo = tri[is_floor, :, :2].reshape(-1, 2).min(axis=0)
        hi = tri[is_floor, :, :2].reshape(-1, 2).max(axis=0)
        first = np.floor(lo / cell_m).astype(np.int64) - GRID_PAD_CELLS  # aligned to multiples of cell_m
        last = np.ceil(hi / cell_m).astype(np.int64) + GRID_PAD_CELLS
        cols, rows = (last - first).tolist()
        ox, oy = (round(float(f * cell_m), 9) for f in first)  # -0.3, not -0.30000000000000004
        grid = Grid((ox, oy), cell_m, (rows, cols))
        floor = floor_cells(grid, tri[is_floor])
        obstacle = band_cells(grid, tri, fh + obstacle_min_height_m, fh + agent_height_m)
        nav = navigable_from_masks(floor, obstacle, agent_radius_m, cell_m, keep)
        return cls(nav, grid.origin.tolist(), cell_m, fh, floor, obstacle)

    # ------------------------------------------------------------------ coordinates

    @property
    def shape(self) -> tuple[int, int]:
        return self.navigable.shape  # type: ignore[return-value]

    @property
    def area_m2(self) -> float:
        return float(self.navigable.sum()) * self.cell_m**2

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world x, y -> (..., 2) int64 (row, col); may lie outside the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.cell_m)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.cell_m)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """(..., 2) (row, col) -> (..., 2) world x, y of the cell centres."""
        rc = np.asarray(rc, dtype=np.float64)
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.cell_m
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.cell_m
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1])

    def is_navigable(self, xy: np.ndarray) -> np.ndarray:
        """Bool array (...) for points (..., 2); False outside the grid."""
        rc = self.world_to_cell(xy)
        ok = self.in_bounds(rc)
        out = np.zeros(rc.shape[:-1], dtype=bool)
        out[ok] = self.navigable[rc[ok][..., 0], rc[ok][..., 1]]
        return out

    def value_at(self, grid_values: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Look up an (H, W) field at points (..., 2) (cell containing each); inf outside."""
        rc = self.world_to_cell(xy)
        ok = self.in_bounds(rc)
        out = np.full(rc.shape[:-1], np.inf)
        out[ok] = grid_values[rc[ok][..., 0], rc[ok][..., 1]]
        return out

    def snap(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) points -> centres of the nearest navigable cells (nearest to the cell)."""
        if "nearest" not in self._cache:
            if not self.navigable.any():
                raise ValueError("NavGrid has no navigable cell to snap to")
            _, idx = ndimage.distance_transform_edt(~self.navigable, return_indices=True)
            self._cache["nearest"] = idx
        idx = self._cache["nearest"]
        rc = self.world_to_cell(xy)
        r = np.clip(rc[..., 0], 0, self.shape[0] - 1)
        c = np.clip(rc[..., 1], 0, self.shape[1] - 1)
        return self.cell_to_world(np.stack([idx[0][r, c], idx[1][r, c]], axis=-1))

    def sample_navigable(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2) centres of navigable cells drawn uniformly (with replacement)."""
        cells = np.argwhere(self.navigable)
        if len(cells) == 0:
            raise ValueError("NavGrid has no navigable cell to sample")
        return self.cell_to_world(cells[rng.integers(0, len(cells), size=n)])

    # ------------------------------------------------------------------ geodesics

    def components(self) -> np.ndarray:
        """(H, W) int32 labels of the 4-connected navigable components (0 = not navigable)."""
        if "labels" not in self._cache:
            self._cache["labels"] = ndimage.label(self.navigable, structure=FOUR_CONNECTED)[0]
        return self._cache["labels"]

    def geodesic_field(self, targets: np.ndarray) -> np.ndarray:
        """(H, W) float64 metres from each navigable cell centre to the nearest target cell.

        Distance is measured over navigable cells only; target cells that are not
        navigable are ignored (pass navigable target regions). np.inf where unreachable.
        """
        targets = self._check_mask(targets, "targets")
        return fmm_field(self.navigable, targets & self.navigable, self.cell_m, self.components())

    def _check_mask(self, mask: np.ndarray, name: str) -> np.ndarray:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.shape:
            raise ValueError(f"{name} must have the grid's shape {self.shape}, got {mask.shape}")
        return mask

    def geodesic_distance(self, a_xy: np.ndarray, b_xy: np.ndarray) -> float:
        """Metres from a to b over navigable cells (cell centres); inf if either is off it."""
        a_rc, b_rc = self.world_to_cell(a_xy), self.world_to_cell(b_xy)
        if not (self.is_navigable(a_xy) and self.is_navigable(b_xy)):
            return float("inf")
        key = (int(b_rc[0]), int(b_rc[1]))
        fields: OrderedDict = self._cache["fields"]
        if key not in fields:
            mask = np.zeros(self.shape, dtype=bool)
            mask[key] = True
            fields[key] = self.geodesic_field(mask)
            if len(fields) > FIELD_CACHE_SIZE:
                fields.popitem(last=False)
        fields.move_to_end(key)
        return float(fields[key][a_rc[0], a_rc[1]])


def fmm_field(traversable: np.ndarray, targets: np.ndarray, cell_m: float,
              labels: np.ndarray | None = None) -> np.ndarray:
    """Fast-marching metres from every traversable cell centre to the nearest target cell.

    Only the 4-connected components of ``traversable`` that hold a target are marched
    (the rest is np.inf, never a large finite number); ``labels`` may pass those
    components when the caller has them cached.
    """
    tgt = targets & traversable
    out = np.full(traversable.shape, np.inf)
    if not tgt.any():
        return out
    if labels is None:
        labels = ndimage.label(traversable, structure=FOUR_CONNECTED)[0]
    reach = np.isin(labels, np.unique(labels[tgt])) & traversable
    rows, cols = np.flatnonzero(reach.any(axis=1)), np.flatnonzero(reach.any(axis=0))
    win = (slice(max(rows[0] - 1, 0), rows[-1] + 2), slice(max(cols[0] - 1, 0), cols[-1] + 2))
    sub_reach, sub_tgt = reach[win], tgt[win]
    sub = np.zeros(sub_reach.shape)
    if (sub_reach & ~sub_tgt).any():
        phi = ndimage.distance_transform_edt(~sub_tgt) * cell_m - cell_m
        d = skfmm.distance(np.ma.MaskedArray(phi, mask=~sub_reach), dx=cell_m)
        sub = np.array(np.ma.filled(d, np.inf), dtype=np.float64) + cell_m
    sub[sub_tgt] = 0.0
    sub[~sub_reach] = np.inf
    out[win] = sub
    return out
