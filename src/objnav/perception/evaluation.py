"""Quality of a segmenter on rendered frames: pixel IoU, object recall by distance, false positives.

A pixel counts as category c when its score is at least ``min_score`` (the mapper's
``category_min_score``: exactly what an agent maps). Per category:

* pixel IoU, precision and recall over all frames (and the IoU pooled over the goal
  categories: all their pixels counted together, steadier on few frames);
* object recall: every goal instance with at least :data:`MIN_VISIBLE_PIXELS` visible
  pixels in a frame is one object view; it is detected when at least
  :data:`DETECTED_SHARE` of its pixels are predicted as its category. Its distance is
  the median depth of its pixels, binned by :data:`DISTANCE_BINS_M`;
* false-positive frames: a frame has a confident false positive of c when a connected
  blob of at least :data:`MIN_BLOB_PIXELS` pixels predicted c has less than
  :data:`BLOB_OVERLAP_SHARE` of its pixels on (or within :data:`BLOB_TOLERANCE_PX` of)
  true c pixels. What such blobs lie on (the true category of their pixels: a stool, a
  monitor, a wall) is counted too, to say why a category misses the floor.

The quality floor (issue 10) for every goal category: recall of object views within
:data:`NEAR_M` of at least :data:`FLOOR_RECALL`, and at most :data:`FLOOR_FP_FRAMES` of
the frames with a confident false positive.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy import ndimage

from objnav.perception.metrics import CategoryMetrics, FrameTiming, SegmenterMetrics
from objnav.perception.renders import FrameSet
from objnav.perception.segmenter import Segmenter
from objnav.sim.categories import CATEGORIES, GOAL_CATEGORIES
from objnav.types import FAR_TOLERANCE_M, CameraIntrinsics, Observations

MIN_VISIBLE_PIXELS = 20
DETECTED_SHARE = 0.3
DISTANCE_BINS_M = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)  # the last bin is "5 m and beyond" (depth at its limit)
NEAR_M = 3.0
MIN_BLOB_PIXELS = 16
BLOB_OVERLAP_SHARE = 0.1
BLOB_TOLERANCE_PX = 2
FLOOR_RECALL = 0.7
FLOOR_FP_FRAMES = 0.10
EVAL_BATCH = 16
TIMING_FRAMES = 200
TIMING_WARMUP = 10
FP_SOURCES_SHOWN = 3  # the categories most of a goal's false-positive pixels lie on
EIGHT = np.ones((3, 3), dtype=bool)


@dataclass
class CategoryStats:
    """Counts of one goal category, accumulated frame by frame."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    views: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_BINS_M), np.int64))
    detected: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_BINS_M), np.int64))
    near_views: int = 0
    near_detected: int = 0
    fp_frames: int = 0
    fp_on: np.ndarray = field(default_factory=lambda: np.zeros(len(CATEGORIES), np.int64))  # false-blob pixels by true category

    def fp_sources(self) -> dict[str, float]:
        """The categories most false-blob pixels lie on, with their shares of those pixels."""
        total = int(self.fp_on.sum())
        top = np.argsort(-self.fp_on, kind="stable")[:FP_SOURCES_SHOWN]
        return {CATEGORIES[i]: float(self.fp_on[i] / total) for i in top if total and self.fp_on[i]}

    def summary(self, frames: int) -> CategoryMetrics:
        """The category's figures over ``frames`` frames."""
        near = self.near_detected / self.near_views if self.near_views else float("nan")
        fp_share = self.fp_frames / max(1, frames)
        return CategoryMetrics(
            iou=self.tp / max(1, self.tp + self.fp + self.fn),
            precision=self.tp / max(1, self.tp + self.fp),
            recall=self.tp / max(1, self.tp + self.fn),
            recall_by_distance=tuple(float(d / v) if v else None for d, v in zip(self.detected, self.views)),
            views_by_distance=tuple(self.views.tolist()),
            near_recall=near, near_views=self.near_views,
            fp_frame_share=fp_share,
            fp_sources=self.fp_sources(),
            passes=bool(self.near_views and near >= FLOOR_RECALL and fp_share <= FLOOR_FP_FRAMES),
        )


def distance_bin(distance_m: float) -> int:
    return int(np.searchsorted(DISTANCE_BINS_M, distance_m, side="right") - 1)


def frame_stats(stats: list[CategoryStats], pred: np.ndarray, labels: np.ndarray, instance: np.ndarray,
                depth: np.ndarray, far_m: float, semantic: np.ndarray | None = None) -> None:
    """Add one frame: ``pred`` (C, H, W) bool, ``labels`` (H, W) classes, ``instance`` ids, ``depth``
    (and ``semantic`` category ids, to count what false positives lie on)."""
    for g, st in enumerate(stats):
        truth = labels == g + 1
        p = pred[g]
        st.tp += int((p & truth).sum())
        st.fp += int((p & ~truth).sum())
        st.fn += int((~p & truth).sum())
        if truth.any():
            ids, counts = np.unique(instance[truth], return_counts=True)
            for iid, n in zip(ids, counts):
                if n < MIN_VISIBLE_PIXELS:
                    continue
                mask = truth & (instance == iid)
                dist = float(np.median(depth[mask]))
                b = len(DISTANCE_BINS_M) - 1 if dist >= far_m else distance_bin(dist)
                hit = p[mask].mean() >= DETECTED_SHARE
                st.views[b] += 1
                st.detected[b] += int(hit)
                if dist <= NEAR_M:
                    st.near_views += 1
                    st.near_detected += int(hit)
        false = false_blobs(p, truth) if p.any() else None
        if false is not None and false.any():
            st.fp_frames += 1
            if semantic is not None:
                st.fp_on += np.bincount(semantic[false], minlength=len(CATEGORIES))[:len(CATEGORIES)]


def false_blobs(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(H, W) bool: the predicted blobs of at least MIN_BLOB_PIXELS that lie (almost) off the true pixels."""
    blobs, n = ndimage.label(pred, structure=EIGHT)
    if n == 0:
        return np.zeros_like(pred, dtype=bool)
    near = ndimage.binary_dilation(truth, iterations=BLOB_TOLERANCE_PX) if truth.any() else truth
    index = np.arange(1, n + 1)
    sizes = ndimage.sum_labels(np.ones_like(pred), blobs, index)
    on_truth = ndimage.sum_labels(near, blobs, index)
    false = (sizes >= MIN_BLOB_PIXELS) & (on_truth < BLOB_OVERLAP_SHARE * sizes)
    return np.concatenate([[False], false])[blobs]


def has_false_blob(pred: np.ndarray, truth: np.ndarray) -> bool:
    """Whether a predicted blob of at least MIN_BLOB_PIXELS lies (almost) off the true pixels."""
    return bool(false_blobs(pred, truth).any())


def frame_observation(frames: FrameSet, i: int, intrinsics: CameraIntrinsics) -> Observations:
    return Observations(rgb=frames.rgb[i], depth=frames.input_depth(i), pose=np.zeros(3), goal=0,
                        intrinsics=intrinsics, depth_range=(0.0, frames.depth_max_m))


def predict_scores(segmenter: Segmenter, frames: FrameSet, index: np.ndarray,
                   intrinsics: CameraIntrinsics) -> np.ndarray:
    """(B, C, H, W) float scores of frames ``index``."""
    obs = [frame_observation(frames, int(i), intrinsics) for i in index]
    return torch.as_tensor(segmenter.predict_batch(obs)).float().numpy()


def evaluate(segmenter: Segmenter, frames: FrameSet, intrinsics: CameraIntrinsics,
             min_score: float) -> SegmenterMetrics:
    """Per-category metrics of ``segmenter`` on ``frames`` (which need instance ids)."""
    if frames.instance is None:
        raise ValueError("evaluate: frames were rendered without instance ids (with_instance=True)")
    stats = [CategoryStats() for _ in GOAL_CATEGORIES]
    far = frames.depth_max_m - FAR_TOLERANCE_M  # a ray that saw nothing holds no object
    for start in range(0, len(frames), EVAL_BATCH):
        index = np.arange(start, min(len(frames), start + EVAL_BATCH))
        pred = predict_scores(segmenter, frames, index, intrinsics) >= min_score
        for j, i in enumerate(index):
            frame_stats(stats, pred[j], frames.labels[i], frames.instance[i], frames.depth[i].astype(np.float32), far,
                        None if frames.semantic is None else frames.semantic[i])
    per = {name: st.summary(len(frames)) for name, st in zip(GOAL_CATEGORIES, stats)}
    tp = sum(st.tp for st in stats)
    return SegmenterMetrics(
        pooled_iou=tp / max(1, tp + sum(st.fp + st.fn for st in stats)),
        frames=len(frames),
        min_score=min_score,
        categories=per,
        mean_iou=float(np.mean([c.iou for c in per.values()])),
        all_pass=all(c.passes for c in per.values()),
    )


def ms_per_frame(segmenter: Segmenter, frames: FrameSet, intrinsics: CameraIntrinsics,
                 n: int = TIMING_FRAMES) -> FrameTiming:
    """Median milliseconds of ``segmenter.predict`` on single frames: wall clock and this
    thread's CPU time (the figure that a shared machine disturbs least). Call it on one
    torch thread."""
    obs = [frame_observation(frames, i % len(frames), intrinsics) for i in range(n + TIMING_WARMUP)]
    wall, cpu = [], []
    for k, o in enumerate(obs):
        t0, c0 = time.perf_counter(), time.thread_time()
        segmenter.predict(o)
        if k >= TIMING_WARMUP:
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
    return FrameTiming(wall_ms=float(np.median(wall) * 1000.0), cpu_ms=float(np.median(cpu) * 1000.0))
