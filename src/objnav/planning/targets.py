"""Goal denoising: accept a mapped target only once the evidence for it is enough.

Once a target is accepted the goal becomes its cells and the agent STOPs near them, so one
spurious detection made permanent (SemExp's bug) ends an episode in failure. The tracker
keeps, per map cell, in how many updates it was detected, groups detected cells into
8-connected clusters, and accepts a cluster only when it is large and persistent enough.

Feed it each frame's own detections (the cells the current frame's target pixels project
to), not the accumulated semantic map: an accumulated map repeats an old detection every
step and would look persistent.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from objnav.planning.config import PlannerConfig, TargetCluster
from objnav.planning.fmm import bounding_box, disk

EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


class TargetTracker:
    """Per-cell detection counts for the goal category and the accepted target clusters.

    A cluster's size is its cell count (after eroding the detections by ``erosion_cells``,
    when set; a cluster that erodes away is rejected, a surviving one keeps all its cells).
    Its frame count is the largest number of updates any one of its cells was detected in
    (a lower bound on the updates that saw the cluster). It is accepted when
    size >= ``min_cells`` and frames >= ``min_frames`` (either one, if not ``require_both``).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        min_cells: int,
        min_frames: int,
        require_both: bool = True,
        erosion_cells: int = 0,
        cluster: TargetCluster | str = TargetCluster.ALL,
    ) -> None:
        if min_cells < 1 or min_frames < 1 or erosion_cells < 0:
            raise ValueError("TargetTracker: min_cells and min_frames must be >= 1, erosion_cells >= 0")
        self.shape = shape
        self.min_cells = min_cells
        self.min_frames = min_frames
        self.require_both = require_both
        self.erosion_cells = erosion_cells
        self.cluster = TargetCluster(cluster)
        self.counts = np.zeros(shape, dtype=np.int32)
        self.updates = 0
        self._accepted = np.zeros(shape, dtype=bool)

    @classmethod
    def from_config(cls, cfg: PlannerConfig, shape: tuple[int, int]) -> "TargetTracker":
        return cls(
            shape,
            min_cells=cfg.min_target_cells,
            min_frames=cfg.min_target_frames,
            require_both=cfg.target_require_both,
            erosion_cells=cfg.target_erosion_cells,
            cluster=cfg.target_cluster,
        )

    def reset(self) -> None:
        """Forget all evidence (new episode)."""
        self.counts[:] = 0
        self.updates = 0
        self._accepted[:] = False

    def update(self, detections: np.ndarray) -> np.ndarray:
        """Add one frame's detected target cells; return the accepted target mask."""
        detections = np.asarray(detections, dtype=bool)
        if detections.shape != self.shape:
            raise ValueError(f"TargetTracker.update: detections {detections.shape} != map {self.shape}")
        self.updates += 1
        if detections.any():
            self.counts[detections] += 1
            self._accepted = self._recompute()
        return self._accepted

    def accepted_mask(self) -> np.ndarray:
        """(H, W) bool: the cells of the accepted target cluster(s); empty when none yet."""
        return self._accepted

    @property
    def found(self) -> bool:
        return bool(self._accepted.any())

    def _recompute(self) -> np.ndarray:
        seen = self.counts > 0
        box = bounding_box(seen)
        out = np.zeros(self.shape, dtype=bool)
        if box is None:
            return out
        pad = self.erosion_cells + 1
        r0, c0 = max(0, box.r0 - pad), max(0, box.c0 - pad)
        r1, c1 = min(self.shape[0], box.r1 + pad), min(self.shape[1], box.c1 + pad)
        seen_w = seen[r0:r1, c0:c1]
        counts_w = self.counts[r0:r1, c0:c1]
        labels, n = ndimage.label(seen_w, structure=EIGHT_CONNECTED)
        if n == 0:
            return out
        index = np.arange(1, n + 1)
        if self.erosion_cells > 0:
            core = ndimage.binary_erosion(seen_w, structure=disk(self.erosion_cells))
            sizes = ndimage.sum_labels(core, labels, index)
        else:
            sizes = ndimage.sum_labels(seen_w, labels, index)
        frames = ndimage.maximum(counts_w, labels, index)
        evidence = ndimage.sum_labels(counts_w, labels, index)
        big = sizes >= self.min_cells
        persistent = np.asarray(frames) >= self.min_frames
        ok = (big & persistent) if self.require_both else (big | persistent)
        if self.erosion_cells > 0:
            ok &= sizes > 0
        keep = index[ok]
        if keep.size == 0:
            return out
        if self.cluster == TargetCluster.BEST:
            keep = keep[[int(np.argmax(np.asarray(evidence)[ok]))]]
        out[r0:r1, c0:c1] = np.isin(labels, keep)
        return out


def choose_goal(long_term_goal: np.ndarray, accepted_target: np.ndarray) -> tuple[np.ndarray, bool]:
    """The planner's goal and whether to STOP on reaching it.

    The goal switches to the target's cells as soon as a target is accepted (and the agent
    STOPs within the success distance); until then it is the long-term goal (no STOP).
    """
    if accepted_target.any():
        return accepted_target, True
    return long_term_goal, False
