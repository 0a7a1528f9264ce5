"""The modular agent's per-frame target projection (flat cell indices) against hand-computed cells.

Map: 480 cells of 5 cm, start at cell (240, 240); a start-frame point (x, y) lies in cell
(floor(y / 0.05 + 240), floor(x / 0.05 + 240)). Camera: 4 x 4 pixels, 90 degrees wide
(f = 2), level, so pixel column u has ray x (u + 0.5 - 2) / 2 = -0.75, -0.25, 0.25, 0.75
and a pixel of z-depth d lies d ahead and -ray_x * d to the left of the agent.
"""

import math

import numpy as np

from objnav.agents.modular_goals import TargetPixels
from objnav.mapping.config import MappingConfig
from objnav.types import CameraIntrinsics, CameraPose, Observations

G = 480
CAMERA = CameraPose(height_m=0.9, tilt_deg=0.0)
X0, Y0 = 0.31, -0.21  # off cell boundaries


def _obs(theta: float) -> Observations:
    depth = np.full((4, 4), 2.0, np.float32)
    depth[0, 2] = 3.5  # beyond the 3 m seen range
    depth[2, 2] = 1.0
    depth[3, 3] = 5.0  # the far limit: no return
    return Observations(rgb=np.zeros((4, 4, 3), np.uint8), depth=depth, pose=np.array([X0, Y0, theta]), goal=0,
                        intrinsics=CameraIntrinsics.from_hfov(4, 4, 90.0), camera=CAMERA, depth_range=(0.5, 5.0))


def _cells(flat: np.ndarray) -> set[tuple[int, int]]:
    return {(int(i) // G, int(i) % G) for i in flat}


def test_seen_cells_are_the_strided_pixels_within_range() -> None:
    pixels = TargetPixels(MappingConfig(global_cells=G))
    # strided pixels (0,0) (0,2) (2,0) (2,2): (0,2) is beyond 3 m; (0,0) and (2,0) are the
    # same column at 2 m: x 0.31 + 2, y -0.21 + 1.5; (2,2) at 1 m: x 1.31, y -0.21 - 0.25
    assert _cells(pixels.seen_indices(_obs(0.0), 3.0)) == {(265, 286), (230, 266)}


def test_target_cells_use_every_valid_target_pixel() -> None:
    pixels = TargetPixels(MappingConfig(global_cells=G))
    target = np.zeros((4, 4), bool)
    target[1, 1] = target[0, 2] = target[3, 3] = True  # (3,3) has no return: dropped
    # (1,1): 2 m, ray -0.25 -> x 2.31, y 0.29; (0,2): 3.5 m, ray 0.25 -> x 3.81, y -1.085
    assert _cells(pixels.cell_indices(_obs(0.0), target)) == {(245, 286), (218, 316)}
    scores = np.where(target, 0.9, 0.2).astype(np.float32)  # scores: from category_min_score (0.5) up
    assert _cells(pixels.cell_indices(_obs(0.0), scores)) == {(245, 286), (218, 316)}
    mask = pixels.cells(_obs(0.0), target)
    assert mask.shape == (G, G) and set(zip(*np.nonzero(mask))) == {(245, 286), (218, 316)}
    # turned round (theta = pi): x = x0 - d, y = y0 + ray_x * d (x -1.69, y -0.71; x -3.19, y 0.665)
    assert _cells(pixels.cell_indices(_obs(math.pi), target)) == {(225, 206), (253, 176)}
    assert pixels.cell_indices(_obs(0.0), np.zeros((4, 4), bool)).size == 0
    assert not pixels.cells(_obs(0.0), np.zeros((4, 4), bool)).any()
