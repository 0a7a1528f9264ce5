"""Small typed values every stage shares: actions, camera intrinsics, observations.

They import no stage, so the built-in simulator, a Habitat adapter, a log replay or a
real robot can all produce :class:`Observations`, and tests can build them by hand.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from objnav.embodiment import CAMERA_HEIGHT_M

# The depth sensor's range (the paper's and SemExp's 0.5-5 m); readings are clipped to it.
DEPTH_MIN_M = 0.5
DEPTH_MAX_M = 5.0
# Depth within this of the far limit counts as "no return": nothing was seen along that ray
# (the mapper marks no obstacle there, perception scores no object).
FAR_TOLERANCE_M = 1e-3


class Action(enum.IntEnum):
    """The four ObjectNav actions, numbered as in Habitat."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; principal point at the image centre by default."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> "CameraIntrinsics":
        """Square pixels: the vertical FOV follows from the horizontal one and the aspect."""
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width=width, height=height, fx=f, fy=f, cx=width / 2.0, cy=height / 2.0)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame directions with unit forward component.

        Camera frame: x right, y down, z forward (OpenCV). Ray (u, v) passes through the
        pixel centre (u + 0.5, v + 0.5), so z-depth times this ray is the 3-D point.
        """
        u = (np.arange(self.width, dtype=np.float64) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) + 0.5 - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1).astype(np.float32)


@dataclass(frozen=True)
class CameraPose:
    """Where the camera sits on the agent: height above the floor and downward tilt."""

    height_m: float = CAMERA_HEIGHT_M
    tilt_deg: float = 0.0  # positive looks down


@dataclass
class Observations:
    """One step of sensor input, whatever produced it.

    ``pose`` is (x, y, theta) in metres/radians relative to the episode start: the start
    is the origin, facing +x, theta counter-clockwise (so y points to the agent's left at
    the start). ``depth`` is metric z-depth (H x W, float32) clipped to the sensor's
    range, as Habitat gives it: a pixel at the far limit had no return within range. ``semantic`` holds category ids (:mod:`objnav.sim.categories`) when a
    ground-truth sensor or segmenter provides them.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, clipped to [min, max]
    pose: np.ndarray  # (3,) float: x, y, theta
    goal: int  # goal category index
    intrinsics: CameraIntrinsics
    camera: CameraPose = CameraPose()
    semantic: np.ndarray | None = None  # (H, W) uint8 category ids
    depth_range: tuple[float, float] = (DEPTH_MIN_M, DEPTH_MAX_M)
