"""Goal denoising for a learned segmenter: per-cell log-odds evidence over frames and viewpoints.

A learned segmenter's false positives come and go (a stool read as a chair from one
angle, a dark cabinet front read as a tv for a frame or two), while a real object is
detected whenever it is in view and near enough. The tracker therefore keeps, per map
cell, a log-odds score of "target here" that rises by ``hit_log_odds`` in every frame the
cell is detected and falls by ``miss_log_odds`` in every frame the cell is seen (some
pixel within ``miss_range_m`` projects into it) but not detected, clamped to
[-``clamp``, ``clamp``] (an occupancy-grid update, as in Thrun et al., *Probabilistic
Robotics*, ch. 9). It also counts, per cell, the distinct viewpoints it was detected from:
a new viewpoint begins whenever the agent has moved ``viewpoint_spacing_m`` from where
the last one began, so turning on the spot sees a blob from one viewpoint only.

A cluster (8-connected cells of positive log-odds) is accepted when its best cell
reaches ``accept_log_odds``, some cell of it was detected from ``min_viewpoints``
viewpoints, and it has ``min_cells`` cells. Acceptance is recomputed every frame, so a
target whose evidence falls (close views that do not confirm it) is withdrawn and the
agent explores again instead of stopping at it: one false blob can neither reach the
threshold (a single frame gives ``hit_log_odds``) nor the viewpoint count.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from objnav.planning.config import TargetCluster
from objnav.planning.fmm import bounding_box

EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


class AcceptedTargets:
    """What every tracker answers: the accepted target cells (kept in ``_accepted``)."""

    _accepted: np.ndarray

    def accepted_mask(self) -> np.ndarray:
        """(H, W) bool: the cells of the accepted target cluster(s); empty when none yet."""
        return self._accepted

    @property
    def found(self) -> bool:
        return bool(self._accepted.any())


class EvidenceTracker(AcceptedTargets):
    """Log-odds and viewpoint counts per cell; the accepted target clusters."""

    wants_seen = True

    def __init__(
        self,
        shape: tuple[int, int],
        hit_log_odds: float,
        miss_log_odds: float,
        clamp: float,
        accept_log_odds: float,
        min_viewpoints: int,
        viewpoint_spacing_cells: float,
        min_cells: int = 1,
        cluster: str = "all",
    ) -> None:
        if hit_log_odds <= 0 or miss_log_odds < 0 or clamp <= 0 or not 0 < accept_log_odds <= clamp:
            raise ValueError("EvidenceTracker: need hit_log_odds > 0, miss_log_odds >= 0, 0 < accept_log_odds <= clamp")
        if min_viewpoints < 1 or viewpoint_spacing_cells < 0 or min_cells < 1:
            raise ValueError("EvidenceTracker: min_viewpoints and min_cells must be >= 1, viewpoint spacing >= 0")
        self.shape = shape
        self.hit, self.miss, self.clamp = hit_log_odds, miss_log_odds, clamp
        self.accept = accept_log_odds
        self.min_viewpoints = min_viewpoints
        self.spacing = viewpoint_spacing_cells
        self.min_cells = min_cells
        self.cluster = TargetCluster(cluster)
        self.log_odds = np.zeros(shape, dtype=np.float32)
        self.views = np.zeros(shape, dtype=np.int32)
        self._last_view = np.full(shape, -1, dtype=np.int32)
        self.reset()

    def reset(self) -> None:
        """Forget all evidence (new episode)."""
        self.log_odds[:] = 0.0
        self.views[:] = 0
        self._last_view[:] = -1
        self.updates = 0
        self._view_id = -1
        self._anchor: np.ndarray | None = None
        self._accepted = np.zeros(self.shape, dtype=bool)

    def update(self, detections: np.ndarray, seen: np.ndarray | None = None,
               position_rc: np.ndarray | None = None) -> np.ndarray:
        """Add one frame: detected cells, cells seen at all (None: no misses), agent cell."""
        detections = np.asarray(detections, dtype=bool)
        if detections.shape != self.shape or (seen is not None and np.shape(seen) != self.shape):
            raise ValueError(f"EvidenceTracker.update: detections/seen must be {self.shape}")
        self.updates += 1
        self._advance_viewpoint(position_rc)
        changed = False
        if detections.any():
            self.log_odds[detections] = np.minimum(self.log_odds[detections] + self.hit, self.clamp)
            new_view = detections & (self._last_view != self._view_id)
            self.views[new_view] += 1
            self._last_view[new_view] = self._view_id
            changed = True
        if seen is not None and self.miss > 0:
            missed = np.asarray(seen, dtype=bool) & ~detections & (self.log_odds > -self.clamp)
            if missed.any():
                changed |= bool((self.log_odds[missed] > 0).any())
                self.log_odds[missed] = np.maximum(self.log_odds[missed] - self.miss, -self.clamp)
        if changed:
            self._accepted = self._recompute()
        return self._accepted

    def _advance_viewpoint(self, position_rc: np.ndarray | None) -> None:
        if position_rc is None:
            self._view_id += 1  # no position: every frame is its own viewpoint
            return
        pos = np.asarray(position_rc, dtype=np.float64)
        if self._anchor is None or math.dist(pos, self._anchor) >= self.spacing:
            self._anchor = pos.copy()
            self._view_id += 1

    def _recompute(self) -> np.ndarray:
        positive = self.log_odds > 0
        out = np.zeros(self.shape, dtype=bool)
        box = bounding_box(positive)
        if box is None:
            return out
        window = (slice(box.r0, box.r1), slice(box.c0, box.c1))
        labels, n = ndimage.label(positive[window], structure=EIGHT_CONNECTED)
        if n == 0:
            return out
        index = np.arange(1, n + 1)
        best = np.asarray(ndimage.maximum(self.log_odds[window], labels, index))
        views = np.asarray(ndimage.maximum(self.views[window], labels, index))
        sizes = np.asarray(ndimage.sum_labels(positive[window], labels, index))
        ok = (best >= self.accept) & (views >= self.min_viewpoints) & (sizes >= self.min_cells)
        keep = index[ok]
        if keep.size == 0:
            return out
        if self.cluster == TargetCluster.BEST:
            evidence = np.asarray(ndimage.sum_labels(np.maximum(self.log_odds[window], 0), labels, index))
            keep = keep[[int(np.argmax(evidence[ok]))]]
        out[window] = np.isin(labels, keep)
        return out
