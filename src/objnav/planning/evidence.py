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

Cost: a frame touches a few hundred to a few thousand cells of a 560 x 560 map, so
:meth:`EvidenceTracker.update_cells` works on flat cell indices (what the agent's pixel
projection gives) and never on whole-map masks; cluster acceptance is recomputed only on
the box of the cells ever detected (log-odds can be positive nowhere else).
:meth:`EvidenceTracker.update` takes masks and is the same update.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from objnav.planning.config import TargetCluster
from objnav.planning.fmm import Window, bounding_box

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
        self._hit_box: Window | None = None  # box of every cell detected so far
        self._detected = np.zeros(self.shape[0] * self.shape[1], dtype=bool)  # scratch: this frame's hits

    def update(self, detections: np.ndarray, seen: np.ndarray | None = None,
               position_rc: np.ndarray | None = None) -> np.ndarray:
        """Add one frame: detected cells, cells seen at all (None: no misses), agent cell (masks)."""
        detections = np.asarray(detections, dtype=bool)
        if detections.shape != self.shape or (seen is not None and np.shape(seen) != self.shape):
            raise ValueError(f"EvidenceTracker.update: detections/seen must be {self.shape}")
        seen_flat = None if seen is None else np.flatnonzero(np.asarray(seen, dtype=bool))
        return self.update_cells(np.flatnonzero(detections), seen_flat, position_rc)

    def update_cells(self, detected: np.ndarray, seen: np.ndarray | None = None,
                     position_rc: np.ndarray | None = None) -> np.ndarray:
        """:meth:`update` on flat cell indices (``row * width + col``; repeats allowed)."""
        detected = np.unique(np.asarray(detected, dtype=np.int64))
        size = self._detected.size
        if detected.size and (detected[0] < 0 or detected[-1] >= size):
            raise ValueError(f"EvidenceTracker.update_cells: cell indices must lie in [0, {size})")
        self.updates += 1
        self._advance_viewpoint(position_rc)
        log_odds, changed = self.log_odds.reshape(-1), False
        if detected.size:
            log_odds[detected] = np.minimum(log_odds[detected] + self.hit, self.clamp)
            last_view = self._last_view.reshape(-1)
            new_view = detected[last_view[detected] != self._view_id]
            self.views.reshape(-1)[new_view] += 1
            last_view[new_view] = self._view_id
            self._grow_hit_box(detected)
            changed = True
        if seen is not None and self.miss > 0:
            seen = np.asarray(seen, dtype=np.int64)
            if seen.size and (seen.min() < 0 or seen.max() >= size):
                raise ValueError(f"EvidenceTracker.update_cells: cell indices must lie in [0, {size})")
            self._detected[detected] = True
            missed = seen[~self._detected[seen]]
            self._detected[detected] = False
            before = log_odds[missed]
            keep = before > -self.clamp
            missed, before = missed[keep], before[keep]
            if missed.size:  # repeated cells get the same new value from the same old one
                changed |= bool((before > 0).any())
                log_odds[missed] = np.maximum(before - self.miss, -self.clamp)
        if changed:
            self._accepted = self._recompute()
        return self._accepted

    def _grow_hit_box(self, detected: np.ndarray) -> None:
        rows, cols = np.divmod(detected, self.shape[1])
        box = Window(int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
        old = self._hit_box
        if old is not None:
            box = Window(min(old.r0, box.r0), max(old.r1, box.r1), min(old.c0, box.c0), max(old.c1, box.c1))
        self._hit_box = box

    def _advance_viewpoint(self, position_rc: np.ndarray | None) -> None:
        if position_rc is None:
            self._view_id += 1  # no position: every frame is its own viewpoint
            return
        pos = np.asarray(position_rc, dtype=np.float64)
        if self._anchor is None or math.dist(pos, self._anchor) >= self.spacing:
            self._anchor = pos.copy()
            self._view_id += 1

    def _recompute(self) -> np.ndarray:
        out = np.zeros(self.shape, dtype=bool)
        hits = self._hit_box
        if hits is None:
            return out
        positive = self.log_odds[hits.r0 : hits.r1, hits.c0 : hits.c1] > 0
        box = bounding_box(positive)
        if box is None:
            return out
        window = (slice(hits.r0 + box.r0, hits.r0 + box.r1), slice(hits.c0 + box.c0, hits.c0 + box.c1))
        positive = positive[box.r0 : box.r1, box.c0 : box.c1]
        labels, n = ndimage.label(positive, structure=EIGHT_CONNECTED)
        if n == 0:
            return out
        # Per cluster (label 1..n; 0 is no cluster): its best cell reaches the threshold iff
        # some cell of it does, likewise its most viewpoints; its size is its cell count.
        ok = np.zeros(n + 1, dtype=bool)
        ok[labels[self.log_odds[window] >= self.accept]] = True
        viewed = np.zeros(n + 1, dtype=bool)
        viewed[labels[self.views[window] >= self.min_viewpoints]] = True
        ok &= viewed & (np.bincount(labels.reshape(-1), minlength=n + 1) >= self.min_cells)
        ok[0] = False
        if not ok.any():
            return out
        if self.cluster == TargetCluster.BEST:
            index = np.arange(1, n + 1)
            evidence = np.asarray(ndimage.sum_labels(np.maximum(self.log_odds[window], 0), labels, index))
            keep = index[ok[1:]]
            ok[:] = False
            ok[keep[int(np.argmax(evidence[keep - 1]))]] = True
        out[window] = ok[labels]
        return out
