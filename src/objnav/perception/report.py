"""``objnav perception report``: the learned segmenter's quality on val renders, as files.

Writes into the output folder: ``metrics.json`` (every figure), ``report.md`` (the tables,
pass/fail of the quality floor per category), ``frames.png`` (val frames: RGB, ground
truth, prediction), ``recall_distance.png`` and ``val_loss.png`` (the training curve from
the weights file's own record).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from objnav.fileio import atomic_path, atomic_write_text
from objnav.perception.evaluation import (
    BLOB_OVERLAP_SHARE, DETECTED_SHARE, DISTANCE_BINS_M, FLOOR_FP_FRAMES, FLOOR_RECALL, MIN_BLOB_PIXELS,
    FP_SOURCES_SHOWN, MIN_VISIBLE_PIXELS, NEAR_M, predict_scores,
)
from objnav.perception.metrics import ReportMetrics, SegmenterMetrics
from objnav.perception.renders import FrameSet
from objnav.perception.segmenter import Segmenter
from objnav.sim.categories import GOAL_CATEGORIES
from objnav.types import CameraIntrinsics

# One colour per goal category (chair ... tv), background transparent.
PALETTE = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180]],
                   dtype=np.float32)
OVERLAY_ALPHA = 0.6
PICTURE_FRAMES = 8


def overlay(rgb: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """RGB with goal classes (1..C; 0 none) painted over it."""
    out = rgb.astype(np.float32).copy()
    mask = classes > 0
    out[mask] = (1 - OVERLAY_ALPHA) * out[mask] + OVERLAY_ALPHA * PALETTE[classes[mask] - 1]
    return out.astype(np.uint8)


def pick_frames(frames: FrameSet, n: int) -> np.ndarray:
    """``n`` frames showing goals, spread over the set (most goal classes first within each slice)."""
    shown = np.stack([(frames.labels == c + 1).any(axis=(1, 2)) for c in range(len(GOAL_CATEGORIES))], 1).sum(1)
    slices = np.array_split(np.arange(len(frames)), n)
    return np.array([s[int(np.argmax(shown[s]))] for s in slices if len(s)])


def frames_picture(segmenter: Segmenter, frames: FrameSet, intrinsics: CameraIntrinsics, min_score: float,
                   path: Path) -> None:
    """Rows of val frames: RGB | ground truth | prediction, with a legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    index = pick_frames(frames, PICTURE_FRAMES)
    scores = predict_scores(segmenter, frames, index, intrinsics)
    best = scores.argmax(1)
    pred = np.where(scores.max(1) >= min_score, best + 1, 0)
    fig, axes = plt.subplots(len(index), 3, figsize=(7.5, 1.9 * len(index)))
    for row, i in enumerate(index):
        for col, img in enumerate((frames.rgb[i], overlay(frames.rgb[i], frames.labels[i]),
                                   overlay(frames.rgb[i], pred[row]))):
            ax = axes[row, col]
            ax.imshow(img)
            ax.set_xticks([]); ax.set_yticks([])
            if row == 0:
                ax.set_title(("val frame", "ground truth", "prediction")[col], fontsize=9)
    handles = [Patch(color=PALETTE[g] / 255, label=name) for g, name in enumerate(GOAL_CATEGORIES)]
    fig.legend(handles=handles, loc="lower center", ncol=len(GOAL_CATEGORIES), fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def bin_labels() -> list[str]:
    edges = list(DISTANCE_BINS_M)
    return [f"{a:.0f}-{b:.0f} m" for a, b in zip(edges[:-1], edges[1:])] + [f">= {edges[-1]:.0f} m"]


def recall_picture(metrics: SegmenterMetrics, path: Path) -> None:
    """Object recall by distance bin, one line per goal category."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = bin_labels()
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    for g, name in enumerate(GOAL_CATEGORIES):
        values = [np.nan if v is None else v for v in metrics.categories[name].recall_by_distance]
        ax.plot(range(len(labels)), values, marker="o", color=PALETTE[g] / 255, label=name)
    ax.axhline(FLOOR_RECALL, color="grey", ls="--", lw=1)
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylim(0, 1.02); ax.set_ylabel("object recall"); ax.set_xlabel("distance (median depth of the object)")
    ax.legend(fontsize=7, ncol=3); ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}f}"


def _depth_input(metrics: ReportMetrics) -> str:
    noise = metrics.depth_noise
    if noise is None:
        return "the true depth"
    return (f"the robot's noisy depth sensor (`robot.depth`, Redwood-style, multiplier {noise.multiplier}; "
            "labels and object distances from the true depth)")


def report_markdown(metrics: ReportMetrics, command: str) -> str:
    """``report.md``: the tables of ``metrics`` and what their figures mean."""
    cats, ev, timing = metrics.evaluation.categories, metrics.evaluation, metrics.ms_per_frame
    lines = [
        "# Perception report: the learned segmenter on val renders",
        "",
        f"Regenerate: `{command}`",
        "",
        f"Weights: `{metrics.weights}`; trained on {metrics.train_houses} houses of "
        f"`{metrics.trained_on}` ({metrics.train_frames} frames, {metrics.epochs} epochs). "
        f"Val: {ev.frames} renders of the {metrics.val_houses} val houses of `{metrics.dataset}`"
        f"{' (not the dataset it was trained on: retrain on it)' if metrics.trained_on != metrics.dataset else ''}. "
        "A pixel counts as a "
        f"category at score >= {ev.min_score} (the mapper's `category_min_score`). "
        f"Depth input: {_depth_input(metrics)}.",
        "",
        f"Speed: {timing.cpu_ms:.2f} ms of CPU time ({timing.wall_ms:.2f} ms "
        f"wall clock) per {metrics.resolution} frame on one thread, median of single-frame calls on "
        f"`{metrics.host}` at commit {metrics.commit} (goal: at most 8 ms; `benchmarks/perception.py --json`).",
        "",
        "| category | IoU | precision | recall | recall <= "
        f"{NEAR_M:.0f} m (views) | frames with a confident FP | floor |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in GOAL_CATEGORIES:
        c = cats[name]
        lines.append(f"| {name} | {_fmt(c.iou)} | {_fmt(c.precision)} | {_fmt(c.recall)} | "
                     f"{_fmt(c.near_recall)} ({c.near_views}) | {_fmt(c.fp_frame_share)} | "
                     f"{'pass' if c.passes else 'FAIL'} |")
    lines += [
        f"| mean | {_fmt(ev.mean_iou)} | | | | | {'all pass' if ev.all_pass else 'not all pass'} |",
        "",
        "Object recall by distance (object views; detected when >= "
        f"{DETECTED_SHARE:.0%} of its visible pixels are predicted as its category):",
        "",
        "| category | " + " | ".join(bin_labels()) + " |",
        "|---|" + "---|" * len(DISTANCE_BINS_M),
    ]
    for name in GOAL_CATEGORIES:
        c = cats[name]
        cells = [f"{_fmt(r, 2)} ({v})" for r, v in zip(c.recall_by_distance, c.views_by_distance)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "What the confident false positives lie on (true category of their pixels, share of them):", "",
              "| category | " + " | ".join(f"#{k + 1}" for k in range(FP_SOURCES_SHOWN)) + " |",
              "|---|" + "---|" * FP_SOURCES_SHOWN]
    for name in GOAL_CATEGORIES:
        src = list(cats[name].fp_sources.items())
        cells = [f"{c} {share:.2f}" for c, share in src] + [""] * (FP_SOURCES_SHOWN - len(src))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Quality floor (issue 10), per category: recall of object views within {NEAR_M:.0f} m >= {FLOOR_RECALL}, "
        f"and at most {FLOOR_FP_FRAMES:.0%} of the frames with a confident false positive. An object view is an "
        f"instance with >= {MIN_VISIBLE_PIXELS} visible pixels in a frame, its distance the median depth of "
        f"its pixels. A confident false positive is a blob of >= {MIN_BLOB_PIXELS} pixels predicted as the "
        f"category with < {BLOB_OVERLAP_SHARE:.0%} of its pixels on (or next to) true pixels of it.",
        "",
        "![val frames](frames.png)",
        "",
        "![recall by distance](recall_distance.png)",
        "",
        "![val loss](val_loss.png)",
        "",
    ]
    return "\n".join(lines)


def write_report(out: Path, metrics: ReportMetrics, command: str) -> None:
    """``metrics.json``, ``recall_distance.png`` and ``report.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "metrics.json", json.dumps(metrics.as_dict(), indent=1, sort_keys=True) + "\n")
    recall_picture(metrics.evaluation, out / "recall_distance.png")
    atomic_write_text(out / "report.md", report_markdown(metrics, command))
