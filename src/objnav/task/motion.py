"""Agent motion on the navigable grid: clipped moves, sliding, body-frame motion algebra.

A move is clipped by the navigable area: the agent travels along the commanded segment to
its last navigable point (sampled every quarter cell). Without sliding (the default, as in
the Habitat challenge) that is where it stops; with sliding it then tries to spend the
rest of the move along either world axis (the walls of generated houses are axis-aligned)
and keeps whichever gets further. A step is a collision when the agent moved less than
commanded. A noisy robot (:mod:`objnav.task.noise`) executes a perturbed body-frame motion
through the same clipping, so it collides with the navigable area like the exact one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from objnav.task.episodes import wrap_angle

# Segment sampling for collision checks, as a fraction of a grid cell.
SEGMENT_SAMPLE_FRACTION = 0.25
COLLISION_TOL_M = 1e-6

FreeFn = Callable[[np.ndarray], np.ndarray]  # (N, 2) world points -> (N,) bool


def clip_segment(x: float, y: float, dx: float, dy: float, is_free: FreeFn, sample_m: float) -> tuple[float, float]:
    """End point of the move (x, y) -> (x + dx, y + dy) stopped before the first blocked sample."""
    length = math.hypot(dx, dy)
    if length == 0.0:
        return x, y
    n = max(1, math.ceil(length / sample_m))
    t = np.arange(1, n + 1, dtype=np.float64) / n
    free = np.asarray(is_free(np.stack([x + t * dx, y + t * dy], axis=-1)), dtype=bool)
    blocked = np.flatnonzero(~free)
    if len(blocked) == 0:
        return x + dx, y + dy
    k = int(blocked[0])
    if k == 0:
        return x, y
    return x + t[k - 1] * dx, y + t[k - 1] * dy


def move(
    x: float, y: float, dx: float, dy: float, is_free: FreeFn, sample_m: float, sliding: bool
) -> tuple[float, float, bool]:
    """Clipped (and optionally sliding) move; returns the new position and whether it collided."""
    nx, ny = clip_segment(x, y, dx, dy, is_free, sample_m)
    if sliding:
        rx, ry = x + dx - nx, y + dy - ny
        if math.hypot(rx, ry) > COLLISION_TOL_M:
            options = [clip_segment(nx, ny, rx, 0.0, is_free, sample_m), clip_segment(nx, ny, 0.0, ry, is_free, sample_m)]
            best = max(options, key=lambda p: math.hypot(p[0] - nx, p[1] - ny))
            nx, ny = best
    moved = math.hypot(nx - x, ny - y)
    return nx, ny, moved + COLLISION_TOL_M < math.hypot(dx, dy)


@dataclass
class Pose2D:
    x: float
    y: float
    theta: float

    def to_frame(self, origin: "Pose2D") -> np.ndarray:
        """(x, y, theta) of this pose in the frame of ``origin`` (origin at 0, facing +x)."""
        c, s = math.cos(origin.theta), math.sin(origin.theta)
        dx, dy = self.x - origin.x, self.y - origin.y
        return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(self.theta - origin.theta)])


def body_delta(before: Pose2D, after: Pose2D) -> tuple[float, float, float]:
    """Motion from ``before`` to ``after`` in ``before``'s body frame (along, lateral, yaw)."""
    rel = after.to_frame(before)
    return float(rel[0]), float(rel[1]), float(rel[2])


def compose(pose: np.ndarray, delta: tuple[float, float, float]) -> np.ndarray:
    """Apply a body-frame motion to an (x, y, theta) estimate."""
    x, y, th = (float(v) for v in pose)
    a, b, d = delta
    c, s = math.cos(th), math.sin(th)
    return np.array([x + c * a - s * b, y + s * a + c * b, wrap_angle(th + d)])

