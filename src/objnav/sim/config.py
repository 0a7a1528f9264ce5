"""Settings of the built-in simulator: camera sensor and navigable grid.

The body it simulates (radius, height, camera height, obstacle band) is the run's
:class:`objnav.embodiment.Embodiment`, passed beside this section.
"""

from __future__ import annotations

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
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"sim.width and sim.height must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"sim.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if not 0.0 <= self.depth_min_m < self.depth_max_m:
            raise ValueError("sim.depth_min_m must be >= 0 and below sim.depth_max_m")
        if self.nav_cell_m <= 0:
            raise ValueError("sim.nav_cell_m must be positive")
