"""Settings of the built-in simulator: agent body, camera and navigable grid."""

from __future__ import annotations

from dataclasses import dataclass

AGENT_HEIGHT_M = 0.88
AGENT_RADIUS_M = 0.18
CAMERA_HEIGHT_M = 0.88
HFOV_DEG = 79.0
DEPTH_MIN_M = 0.5
DEPTH_MAX_M = 5.0
NAV_CELL_M = 0.05
# Obstacles are geometry between floor + this clearance and the agent's height.
OBSTACLE_MIN_HEIGHT_M = 0.1


@dataclass
class SimConfig:
    """Sensor and body settings (SPEC section 1); defaults are the paper's."""

    width: int = 640
    height: int = 480
    hfov_deg: float = HFOV_DEG
    camera_height_m: float = CAMERA_HEIGHT_M
    camera_tilt_deg: float = 0.0
    depth_min_m: float = DEPTH_MIN_M
    depth_max_m: float = DEPTH_MAX_M
    agent_height_m: float = AGENT_HEIGHT_M
    agent_radius_m: float = AGENT_RADIUS_M
    nav_cell_m: float = NAV_CELL_M
    obstacle_min_height_m: float = OBSTACLE_MIN_HEIGHT_M
    rgb_noise: float = 0.03
    textures: bool = True  # procedural surface textures (objnav.sim.textures); False: flat colours
    semantic_sensor: bool = True

    def validate(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"sim.width and sim.height must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"sim.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if not 0.0 <= self.depth_min_m < self.depth_max_m:
            raise ValueError("sim.depth_min_m must be >= 0 and below sim.depth_max_m")
        if self.agent_radius_m <= 0 or self.nav_cell_m <= 0:
            raise ValueError("sim.agent_radius_m and sim.nav_cell_m must be positive")
