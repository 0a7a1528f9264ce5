"""Per-house lighting: one directional light plus ambient, drawn from the house seed.

Real homes differ in how bright they are and where the light comes from (windows, lamps).
The renderer shades each face with ``intensity * (ambient + (1 - ambient) * |n . l|)``
(two-sided Lambert); houses store their own values in ``Scene.metadata['lighting']``,
and scenes without them (external meshes) get the defaults below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# Default light (unit vector towards the light, world frame, Z up) and ambient share.
# Walls facing x and walls facing y get different brightness, which helps perception.
LIGHT_DIRECTION: tuple[float, float, float] = (0.3, 0.5, 0.81)
AMBIENT = 0.35
INTENSITY = 1.0
# Ranges a house draws from: light elevation above the horizon, ambient share, overall gain.
ELEVATION_RANGE_DEG = (30.0, 75.0)
AMBIENT_RANGE = (0.25, 0.5)
INTENSITY_RANGE = (0.8, 1.15)
METADATA_KEY = "lighting"


@dataclass(frozen=True)
class Lighting:
    direction: tuple[float, float, float] = LIGHT_DIRECTION
    ambient: float = AMBIENT
    intensity: float = INTENSITY

    def factors(self, normals: np.ndarray) -> np.ndarray:
        """Brightness per face for unit normals (F x 3)."""
        light = np.asarray(self.direction, dtype=np.float64)
        light = light / np.linalg.norm(light)
        return self.intensity * (self.ambient + (1.0 - self.ambient) * np.abs(normals @ light))

    def to_metadata(self) -> dict[str, Any]:
        return {"direction": [round(v, 6) for v in self.direction], "ambient": round(self.ambient, 6),
                "intensity": round(self.intensity, 6)}

    @classmethod
    def from_metadata(cls, metadata: dict[str, Any]) -> "Lighting":
        """The scene's lighting, or the defaults when it has none (or a malformed entry)."""
        doc = metadata.get(METADATA_KEY)
        if not isinstance(doc, dict):
            return cls()
        try:
            direction = tuple(float(v) for v in doc["direction"])
            out = cls((direction[0], direction[1], direction[2]), float(doc["ambient"]), float(doc["intensity"]))
        except (KeyError, TypeError, ValueError, IndexError):
            return cls()
        return out if np.linalg.norm(out.direction) > 0 else cls()


def draw_lighting(rng: np.random.Generator) -> Lighting:
    """One house's light: any azimuth, a plausible elevation, ambient share and gain."""
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    elevation = math.radians(rng.uniform(*ELEVATION_RANGE_DEG))
    direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
    return Lighting(direction, float(rng.uniform(*AMBIENT_RANGE)), float(rng.uniform(*INTENSITY_RANGE)))
