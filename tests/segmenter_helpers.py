"""What the learned segmenter's tests share: a small random RGB-D frame."""

from __future__ import annotations

import numpy as np

from objnav.types import CameraIntrinsics, Observations

H, W = 48, 64


def random_frame(rng: np.random.Generator) -> Observations:
    """An H x W frame of random colours and depths (0.5-5 m), at the robot's 79 degree field of view."""
    return Observations(rgb=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                        depth=rng.uniform(0.5, 5.0, (H, W)).astype(np.float32), pose=np.zeros(3), goal=0,
                        intrinsics=CameraIntrinsics.from_hfov(W, H, 79.0))
