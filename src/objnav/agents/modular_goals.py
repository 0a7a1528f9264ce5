"""Two pieces of the modular agent's goal handling, kept apart to keep the loop readable.

:class:`TargetPixels` projects one frame's target pixels into global-map cells (the
tracker's per-frame evidence); :class:`ApproachGoal` turns a target the planner cannot
reach into the free cells within reach of it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from objnav.mapping.config import MappingConfig
from objnav.mapping.projection import agent_frame_directions
from objnav.types import FAR_TOLERANCE_M, CameraIntrinsics, CameraPose, Observations

NO_CELLS = np.zeros(0, dtype=np.int64)
SEEN_STRIDE = 2  # pixel stride of the cells a frame sees (at 3 m a pixel spans ~3 cm, a cell 5 cm)


class TargetPixels:
    """Global-map cells that one frame's target pixels project to (the tracker's input).

    The mapper folds every frame into accumulated maps; the tracker needs each frame's
    own detections, so the few target pixels are projected here with the same geometry
    (agent-frame pixel directions, pose, cell convention) and validity rules.
    """

    def __init__(self, cfg: MappingConfig) -> None:
        self.cfg = cfg
        self._dirs: dict[tuple[CameraIntrinsics, CameraPose], tuple[np.ndarray, np.ndarray]] = {}
        self._empty = np.zeros((cfg.global_cells, cfg.global_cells), dtype=bool)
        self._empty.flags.writeable = False  # returned on every frame without a detection

    def cells(self, obs: Observations, target: np.ndarray) -> np.ndarray:
        """(G, G) bool detections of this frame; ``target`` (H, W) mask or scores of the goal."""
        flat = self.cell_indices(obs, target)
        if flat.size == 0:
            return self._empty
        out = np.zeros((self.cfg.global_cells, self.cfg.global_cells), dtype=bool)
        out.reshape(-1)[flat] = True
        return out

    def cell_indices(self, obs: Observations, target: np.ndarray) -> np.ndarray:
        """:meth:`cells` as flat cell indices ``row * G + col`` (int64, may repeat)."""
        cfg = self.cfg
        depth = np.asarray(obs.depth, dtype=np.float32)
        hit = target >= cfg.category_min_score if np.issubdtype(target.dtype, np.floating) else target.astype(bool)
        if not hit.any():  # most frames: no target pixel at all
            return NO_CELLS
        far = float(obs.depth_range[1]) - FAR_TOLERANCE_M
        hit = hit & np.isfinite(depth) & (depth > 0) & (depth < far)
        if cfg.map_range_m is not None:
            hit &= depth <= cfg.map_range_m
        return self._project(obs, depth, hit, strided=False)

    def seen_indices(self, obs: Observations, max_range_m: float) -> np.ndarray:
        """Flat indices of the cells that this frame's pixels within ``max_range_m`` see (every
        :data:`SEEN_STRIDE`-th row and column: the tracker's misses need no more)."""
        sub = np.asarray(obs.depth, dtype=np.float32)[::SEEN_STRIDE, ::SEEN_STRIDE]
        return self._project(obs, sub, np.isfinite(sub) & (sub > 0) & (sub <= max_range_m), strided=True)

    def _project(self, obs: Observations, depth: np.ndarray, hit: np.ndarray, strided: bool) -> np.ndarray:
        """Flat cells of the ``hit`` pixels of ``depth`` (the full frame or its strided grid).

        The cell convention of :func:`~objnav.mapping.state.metres_to_cells`, written out on
        1-D arrays of the forward and left components only (the height is not needed).
        """
        cfg = self.cfg
        key = (obs.intrinsics, obs.camera)
        if key not in self._dirs:
            full = agent_frame_directions(obs.intrinsics, obs.camera).numpy().astype(np.float64)
            self._dirs[key] = tuple(  # (forward, left) per pixel, of the full frame and the strided grid
                (np.ascontiguousarray(grid[..., 0]).reshape(-1), np.ascontiguousarray(grid[..., 1]).reshape(-1))
                for grid in (full, full[::SEEN_STRIDE, ::SEEN_STRIDE]))
        fwd, left = self._dirs[key][1 if strided else 0]
        pixels = np.flatnonzero(hit)
        d = depth.reshape(-1)[pixels].astype(np.float64)
        d_fwd, d_left = d * fwd[pixels], d * left[pixels]
        x0, y0, theta = (float(v) for v in obs.pose)
        c, s = math.cos(theta), math.sin(theta)
        g = cfg.global_cells
        half = g / 2.0
        row = np.floor((y0 + s * d_fwd + c * d_left) / cfg.cell_m + half).astype(np.int64)
        col = np.floor((x0 + c * d_fwd - s * d_left) / cfg.cell_m + half).astype(np.int64)
        ok = (row >= 0) & (row < g) & (col >= 0) & (col < g)
        return row[ok] * g + col[ok]


class ApproachGoal:
    """Free cells within reach of a target the planner cannot reach (goal-band too narrow).

    The planner lets its field into a band of the dilation radius around target cells; a
    tv on a deep cabinet or a plant behind a table stays walled off. Then the goal becomes
    the unblocked cells within ``reach_m`` (straight line) of the target, and arriving
    there within the planner's ``goal_reached_m`` keeps the agent inside the success
    distance: ``reach_m = success - margin - goal_reached``.
    """

    def __init__(self, reach_m: float, cell_m: float) -> None:
        self.reach_cells = max(0.0, reach_m / cell_m)
        self.target: np.ndarray | None = None
        self.mask = np.zeros((0, 0), dtype=bool)

    def clear(self) -> None:
        self.target = None

    def holds(self, target: np.ndarray) -> bool:
        """Whether an approach goal was built for exactly this target mask."""
        return self.target is not None and self.target.shape == target.shape and np.array_equal(self.target, target)

    def build(self, target: np.ndarray, obstacle: np.ndarray) -> None:
        """Approach cells of ``target`` (computed on its bounding box grown by the reach)."""
        self.target = target.copy()
        self.mask = np.zeros(target.shape, dtype=bool)
        rows, cols = np.nonzero(target)
        if rows.size == 0:
            return
        pad = int(math.ceil(self.reach_cells)) + 1
        r0, c0 = max(0, rows.min() - pad), max(0, cols.min() - pad)
        r1, c1 = min(target.shape[0], rows.max() + pad + 1), min(target.shape[1], cols.max() + pad + 1)
        dist = ndimage.distance_transform_edt(~target[r0:r1, c0:c1])
        self.mask[r0:r1, c0:c1] = (dist <= self.reach_cells) & ~target[r0:r1, c0:c1] & ~obstacle[r0:r1, c0:c1]
