"""Tiny raster helpers for video frames: nearest resize, depth colours, lines and discs.

Frames are composed with numpy (a few hundred per episode); matplotlib is used once per
episode at most (the ground-truth plan background), never per step.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps

LINE_SAMPLES_PER_PIXEL = 2  # points sampled per pixel of segment length when drawing lines
DEPTH_COLORMAP = "viridis"
LUT_SIZE = 256


def resize_nearest(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """Nearest-neighbour resize of an (H, W, ...) array (cheap, keeps flat colours exact)."""
    h, w = img.shape[:2]
    rows = (np.arange(height) * h) // height
    cols = (np.arange(width) * w) // width
    return img[rows[:, None], cols[None, :]]


def depth_lut() -> np.ndarray:
    """(LUT_SIZE, 3) uint8 colours of the depth colormap."""
    cmap = colormaps[DEPTH_COLORMAP]
    return (cmap(np.linspace(0.0, 1.0, LUT_SIZE))[:, :3] * 255.0 + 0.5).astype(np.uint8)


def colorize_depth(depth: np.ndarray, lo: float, hi: float, lut: np.ndarray) -> np.ndarray:
    """Metric depth (H, W) -> RGB (H, W, 3) uint8, ``lo`` dark to ``hi`` bright."""
    t = np.clip((np.asarray(depth, dtype=np.float32) - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
    return lut[(t * (len(lut) - 1)).astype(np.intp)]


def draw_polyline(img: np.ndarray, cols_rows: np.ndarray, color: tuple[int, int, int], width: int = 1) -> None:
    """Draw a polyline through (N, 2) pixel points (col, row), in place, clipped to the image."""
    pts = np.asarray(cols_rows, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return
    if len(pts) == 1:
        samples = pts
    else:
        seg = np.diff(pts, axis=0)
        counts = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) * LINE_SAMPLES_PER_PIXEL)).astype(int)
        t = np.concatenate([np.arange(n) / n for n in counts])
        starts = np.repeat(pts[:-1], counts, axis=0)
        samples = np.concatenate([starts + np.repeat(seg, counts, axis=0) * t[:, None], pts[-1:]])
    h, w = img.shape[:2]
    half = width // 2
    for dr in range(-half, width - half):
        for dc in range(-half, width - half):
            c = np.round(samples[:, 0]).astype(int) + dc
            r = np.round(samples[:, 1]).astype(int) + dr
            ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            img[r[ok], c[ok]] = color


def draw_disc(img: np.ndarray, col: float, row: float, radius: float, color: tuple[int, int, int],
              ring: bool = False) -> None:
    """A filled disc (or a one-pixel ring) centred at pixel (col, row), in place."""
    h, w = img.shape[:2]
    r0, r1 = max(0, int(row - radius - 1)), min(h, int(row + radius + 2))
    c0, c1 = max(0, int(col - radius - 1)), min(w, int(col + radius + 2))
    if r0 >= r1 or c0 >= c1:
        return
    rr, cc = np.mgrid[r0:r1, c0:c1]
    d = np.hypot(rr - row, cc - col)
    mask = (np.abs(d - radius) <= 0.6) if ring else (d <= radius)
    img[r0:r1, c0:c1][mask] = color


def draw_heading(img: np.ndarray, col: float, row: float, heading_up: float, length: float,
                 color: tuple[int, int, int]) -> None:
    """A short line from (col, row) along a heading measured CCW from +col with rows growing down."""
    end = (col + length * np.cos(heading_up), row - length * np.sin(heading_up))
    draw_polyline(img, np.array([[col, row], end]), color, width=2)
