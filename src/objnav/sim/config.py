"""Settings of the built-in simulator: camera sensor and navigable grid.

The body it simulates (radius, height, camera height, obstacle band) is the run's
:class:`objnav.embodiment.Embodiment`, passed beside this section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from objnav.types import DEPTH_MAX_M, DEPTH_MIN_M  # the sensor's range, shared by every stage

HFOV_DEG = 79.0
NAV_CELL_M = 0.05
RGB_NOISE_STD = 0.03  # relative brightness noise of a texel (a gain std): sensor grain on plain surfaces


@dataclass
class SimConfig:
    """Sensor and grid settings (SPEC section 1); defaults are the paper's."""

    width: int = 640
    height: int = 480
    hfov_deg: float = HFOV_DEG
    camera_tilt_deg: float = 0.0
    depth_min_m: float = DEPTH_MIN_M
    depth_max_m: float = DEPTH_MAX_M
    nav_cell_m: float = NAV_CELL_M
    rgb_noise: float = RGB_NOISE_STD
    textures: bool = True  # procedural surface textures (objnav.sim.textures); False: flat colours
    semantic_sensor: bool = True

    def validate(self) -> None:
        # Every comparison is written so that NaN fails it (NaN compares false), and each
        # field is checked alone first, so a message names the field that is wrong.
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"sim.width and sim.height must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"sim.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if not -90.0 < self.camera_tilt_deg < 90.0:
            raise ValueError(f"sim.camera_tilt_deg must be in (-90, 90), got {self.camera_tilt_deg}")
        if not 0.0 <= self.depth_min_m < math.inf:
            raise ValueError(f"sim.depth_min_m must be a finite number >= 0, got {self.depth_min_m}")
        if not 0.0 < self.depth_max_m < math.inf:
            raise ValueError(f"sim.depth_max_m must be a finite number > 0, got {self.depth_max_m}")
        if not self.depth_min_m < self.depth_max_m:
            raise ValueError(f"sim.depth_min_m ({self.depth_min_m}) must be below sim.depth_max_m ({self.depth_max_m})")
        if not 0.0 < self.nav_cell_m < math.inf:
            raise ValueError(f"sim.nav_cell_m must be a finite number > 0, got {self.nav_cell_m}")
        if not 0.0 <= self.rgb_noise < 1.0:  # the renderer's range
            raise ValueError(f"sim.rgb_noise must be in [0, 1), got {self.rgb_noise}")
