"""Typed ObjectNav episodes and the one conversion between our frame and Habitat's.

Our world is Z up with headings CCW from +x; Habitat files are Y up with the agent facing
-Z at the identity rotation, quaternions [x, y, z, w]. Ours (x, y, z) <-> Habitat
(X, Y, Z) = (x, z, -y), and a rotation by phi about +Y is our heading theta = phi + pi/2.
:mod:`objnav.task.episodes` reads and writes the files with these helpers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Iterable, Sequence

from objnav.sim.categories import goal_index

# Digits kept in files: 1e-6 m and 1e-6 of a unit quaternion are far below a 5 cm cell.
FLOAT_DIGITS = 6
QUATERNION_NORM_TOL = 1e-3


@dataclass(frozen=True)
class ViewPoint:
    """A navigable pose near a goal object (our frame) and how much of the object it sees.

    ``iou`` stands in for Habitat's view IoU: the share of the object's sample points in
    line of sight of the camera there (see :mod:`objnav.task.goals`).
    """

    position: tuple[float, float, float]
    heading: float
    iou: float


@dataclass(frozen=True)
class GoalObject:
    """One instance of the goal category in the episode's scene (our frame)."""

    object_id: int
    object_name: str
    object_category: str
    position: tuple[float, float, float]
    view_points: tuple[ViewPoint, ...] = ()
    room_id: str | None = None
    room_name: str | None = None


@dataclass(frozen=True)
class Episode:
    """One ObjectNav episode in our frame: start pose, target category and its goals.

    ``start_position`` is (x, y, z) with z the floor height; ``start_heading`` radians CCW
    from +x. ``geodesic_distance`` is the start's distance to the success region.
    """

    episode_id: str
    scene_id: str
    start_position: tuple[float, float, float]
    start_heading: float
    object_category: str
    geodesic_distance: float
    euclidean_distance: float
    closest_goal_object_id: int | None = None
    goals: tuple[GoalObject, ...] = field(default=(), compare=False)

    @property
    def goal_index(self) -> int:
        """Index into GOAL_CATEGORIES (the ``objectgoal`` observation)."""
        return goal_index(self.object_category)

    @property
    def goals_key(self) -> str:
        return goals_key(self.scene_id, self.object_category)


def goals_key(scene_id: str, category: str) -> str:
    """Habitat's ``goals_by_category`` key: scene file name, underscore, category."""
    return f"{PurePosixPath(scene_id).name}_{category}"


# --- frame conversion -------------------------------------------------------------------


def to_habitat_position(p: Sequence[float]) -> list[float]:
    x, y, z = (float(v) for v in p)
    return [round_float(x), round_float(z), round_float(-y)]


def from_habitat_position(p: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in p)
    return (x, -z, y)


def heading_to_quaternion(theta: float) -> list[float]:
    """Habitat rotation [x, y, z, w] about +Y for our heading ``theta``."""
    phi = theta - math.pi / 2.0
    return [0.0, round_float(math.sin(phi / 2.0)), 0.0, round_float(math.cos(phi / 2.0))]


def quaternion_to_heading(q: Sequence[float]) -> float:
    """Our heading of the horizontal part of Habitat's forward (-Z) rotated by ``q``."""
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise ValueError(f"not a unit quaternion: {list(q)}")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    # Rotate v = (0, 0, -1): v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z).
    fx = -2.0 * (w * y + x * z)
    fz = -1.0 + 2.0 * (x * x + y * y)
    if math.hypot(fx, fz) < 1e-6:
        raise ValueError(f"rotation {list(q)} points the agent straight up or down")
    return wrap_angle(math.atan2(-fz, fx))


def wrap_angle(theta: float) -> float:
    """Wrap to (-pi, pi]."""
    return math.pi - (math.pi - theta) % (2.0 * math.pi)


def round_float(v: float) -> float:
    out = round(float(v), FLOAT_DIGITS)
    return 0.0 if out == 0.0 else out  # no "-0.0" in files


def episodes_by_scene(episodes: Iterable[Episode]) -> dict[str, list[Episode]]:
    """Group episodes by scene_id, keeping their order."""
    out: dict[str, list[Episode]] = {}
    for ep in episodes:
        out.setdefault(ep.scene_id, []).append(ep)
    return out
