"""What the house tests share: the generated houses (a module fixture), their seeds, the
generator's wall and door-frame sizes and a room's bounding rectangle."""

from __future__ import annotations

import numpy as np
import pytest

from objnav.sim.house import HouseConfig, generate_house
from objnav.sim.scene import Scene

SEEDS = tuple(range(12))
T = HouseConfig().wall_thickness_m
FRAME = HouseConfig().door_frame_width_m


@pytest.fixture(scope="module")
def houses() -> dict[int, Scene]:
    return {s: generate_house(s) for s in SEEDS}


def _rect(room) -> tuple[float, float, float, float]:
    p = np.asarray(room.polygon)
    return float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max())
