"""Colour palettes for houses: wall paints, floors per room type, furniture materials.

A house draws one :class:`HouseMaterials` (its paints, floors and a furniture style) so
houses look different from each other while one house stays coherent; single objects
still deviate from the house style now and then, as real furniture does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from objnav.sim.textures import MATERIAL_TEXTURE, TEXTURE_ID, Tinted

RGB = tuple[int, int, int]

WALL_PAINTS: dict[str, RGB] = {
    "white": (236, 234, 228),
    "warm white": (240, 233, 218),
    "light grey": (206, 206, 203),
    "greige": (192, 184, 172),
    "beige": (222, 207, 182),
    "sage": (183, 196, 168),
    "mint": (196, 222, 204),
    "pale blue": (188, 204, 222),
    "blush": (228, 198, 190),
    "butter": (238, 225, 178),
    "terracotta": (196, 128, 98),
    "slate blue": (112, 130, 152),
    "charcoal": (92, 94, 98),
}
EXTERIOR_PAINTS: dict[str, RGB] = {
    "stucco": (214, 206, 190),
    "brick": (150, 82, 64),
    "grey render": (160, 160, 156),
    "white render": (230, 230, 226),
}
CALM_PAINTS: tuple[str, ...] = ("white", "warm white", "light grey", "greige", "beige", "sage", "pale blue", "butter")
CEILING_PAINTS: dict[str, RGB] = {"ceiling white": (244, 243, 240), "soft white": (232, 230, 224)}

FLOORS: dict[str, RGB] = {
    "oak": (184, 142, 96),
    "light oak": (210, 178, 134),
    "walnut": (110, 76, 52),
    "cherry": (150, 84, 58),
    "grey wood": (150, 142, 132),
    "white tile": (226, 226, 222),
    "grey tile": (156, 158, 160),
    "beige tile": (212, 196, 168),
    "terracotta tile": (176, 98, 70),
    "slate tile": (78, 82, 88),
    "beige carpet": (196, 180, 154),
    "grey carpet": (128, 128, 130),
    "blue carpet": (86, 104, 138),
    "concrete": (168, 166, 160),
}
_WOODS = ("oak", "light oak", "walnut", "cherry", "grey wood")
_TILES = ("white tile", "grey tile", "beige tile", "terracotta tile", "slate tile")
_CARPETS = ("beige carpet", "grey carpet", "blue carpet")
FLOORS_BY_ROOM: dict[str, tuple[str, ...]] = {
    "bedroom": (*_WOODS, *_CARPETS),
    "bathroom": _TILES,
    "kitchen": (*_TILES, "concrete", "oak", "grey wood"),
    "living room": (*_WOODS, "grey carpet", "beige carpet", "concrete"),
    "dining room": (*_WOODS, "white tile", "beige tile"),
    "office": (*_WOODS, *_CARPETS),
    "hallway": (*_WOODS, *_TILES),
}

FURNITURE: dict[str, dict[str, RGB]] = {
    "wood": {
        "pine": (206, 170, 118),
        "oak": (168, 124, 80),
        "walnut": (96, 64, 44),
        "white lacquer": (232, 230, 226),
        "black lacquer": (40, 40, 42),
        "teak": (140, 92, 56),
    },
    "fabric": {
        "grey felt": (128, 130, 134),
        "navy": (44, 58, 92),
        "mustard": (196, 150, 52),
        "forest": (56, 96, 70),
        "cream": (224, 214, 190),
        "rust": (160, 78, 50),
        "charcoal": (62, 62, 66),
        "teal": (48, 120, 124),
        "blush": (206, 150, 150),
    },
    "linen": {
        "white": (238, 238, 234),
        "sky": (170, 196, 222),
        "sand": (214, 196, 164),
        "sage": (168, 186, 160),
        "lilac": (184, 170, 204),
        "grey": (170, 170, 172),
    },
    "metal": {"steel": (170, 172, 176), "black": (34, 34, 36), "brass": (182, 150, 86), "white": (226, 226, 226)},
    "appliance": {"white": (236, 236, 234), "stainless": (186, 188, 190), "black": (46, 46, 48)},
    "ceramic": {"white": (244, 244, 242), "bone": (232, 226, 212)},
    "stone": {
        "white marble": (228, 226, 220),
        "black granite": (52, 52, 56),
        "butcher block": (178, 128, 80),
        "grey quartz": (150, 150, 150),
    },
    "pot": {
        "terracotta": (178, 96, 62),
        "white": (232, 230, 224),
        "black": (44, 44, 46),
        "grey": (132, 132, 130),
        "blue glaze": (60, 92, 140),
    },
    "plant": {"leaf": (62, 122, 54), "dark leaf": (38, 88, 44), "olive": (104, 126, 58), "fresh": (90, 150, 64)},
    "rug": {
        "red": (150, 50, 48),
        "blue": (56, 76, 120),
        "beige": (200, 180, 146),
        "grey": (120, 120, 122),
        "green": (82, 112, 80),
        "ochre": (186, 140, 60),
    },
}
SCREEN_RGB: RGB = (18, 20, 26)
TV_BEZEL_RGB: RGB = (30, 30, 32)
SOIL_RGB: RGB = (70, 52, 38)
# Floor names -> texture kind (the rest of FLOORS are wood).
FLOOR_TEXTURE: dict[str, str] = {
    **{name: "tile" for name in _TILES}, **{name: "carpet" for name in _CARPETS}, "concrete": "concrete",
}
WALLPAPER_PROBABILITY = 0.2  # a room's walls are papered rather than painted
ACCENT_WALL_PROBABILITY = 0.25  # a room gets its own paint instead of the house paint
STYLE_DEVIATION_PROBABILITY = 0.3  # an object ignores the house style for one material
FLOOR_REDRAW_PROBABILITY = 0.3  # a room draws a new floor (later rooms of its kind share that one)
MATERIAL_TINT_STD = 6.0  # RGB jitter (0-255) of each colour drawn: no two pieces of one wood quite match


def _pick(rng: np.random.Generator, names: tuple[str, ...] | list[str]) -> str:
    return names[int(rng.integers(len(names)))]


@dataclass
class HouseMaterials:
    """The paints and floors of one house and its furniture style (material name per kind)."""

    exterior: str
    ceiling: str
    walls: dict[int, str] = field(default_factory=dict)  # room id -> paint name
    floors: dict[int, str] = field(default_factory=dict)  # room id -> floor name
    style: dict[str, str] = field(default_factory=dict)  # kind -> name in FURNITURE[kind]
    papered: set[int] = field(default_factory=set)  # room ids with wallpaper instead of paint

    def wall_rgb(self, room_id: int | None) -> RGB:
        return EXTERIOR_PAINTS[self.exterior] if room_id is None else WALL_PAINTS[self.walls[room_id]]

    def floor_rgb(self, room_id: int) -> RGB:
        return FLOORS[self.floors[room_id]]

    def wall_texture(self, room_id: int | None) -> int:
        """Texture id of a wall side facing ``room_id`` (None: outside, painted render)."""
        return TEXTURE_ID["wallpaper" if room_id in self.papered else "paint"]

    def floor_texture(self, room_id: int) -> int:
        return TEXTURE_ID[FLOOR_TEXTURE.get(self.floors[room_id], "wood")]

    def ceiling_rgb(self) -> RGB:
        return CEILING_PAINTS[self.ceiling]

    def color(self, rng: np.random.Generator, kind: str) -> np.ndarray:
        """An RGB of material ``kind``: usually the house's choice, sometimes another one."""
        names = sorted(FURNITURE[kind])
        name = self.style[kind]
        if rng.random() < STYLE_DEVIATION_PROBABILITY:
            name = _pick(rng, names)
        tint = rng.normal(0.0, MATERIAL_TINT_STD, size=3)
        rgb = np.clip(np.asarray(FURNITURE[kind][name], dtype=np.float64) + tint, 0, 255)
        return Tinted(rgb, TEXTURE_ID[MATERIAL_TEXTURE[kind]])

    def to_metadata(self) -> dict[str, Any]:
        """Plain JSON-able summary for ``Scene.metadata['materials']``."""
        return {
            "exterior": self.exterior,
            "ceiling": self.ceiling,
            "walls": {str(k): v for k, v in sorted(self.walls.items())},
            "floors": {str(k): v for k, v in sorted(self.floors.items())},
            "style": dict(sorted(self.style.items())),
            "papered": sorted(self.papered),
        }


def choose_materials(rng: np.random.Generator, room_types: list[str]) -> HouseMaterials:
    """Draw one house's materials; ``room_types[i]`` is the type of room id ``i``."""
    paints = sorted(WALL_PAINTS)
    house_paint = _pick(rng, CALM_PAINTS)  # the house colour is a calm one; accents may be bold
    mats = HouseMaterials(exterior=_pick(rng, sorted(EXTERIOR_PAINTS)), ceiling=_pick(rng, sorted(CEILING_PAINTS)))
    for kind in sorted(FURNITURE):
        mats.style[kind] = _pick(rng, sorted(FURNITURE[kind]))
    shared_floor: dict[str, str] = {}
    for room_id, room_type in enumerate(room_types):
        mats.walls[room_id] = _pick(rng, paints) if rng.random() < ACCENT_WALL_PROBABILITY else house_paint
        if room_type != "bathroom" and rng.random() < WALLPAPER_PROBABILITY:
            mats.papered.add(room_id)
        options = FLOORS_BY_ROOM[room_type]
        # Rooms of one kind of floor (the dry rooms, the wet rooms) usually share it.
        wet = room_type in ("bathroom", "kitchen")
        key = "wet" if wet else "dry"
        redraw = key not in shared_floor or shared_floor[key] not in options
        if redraw or rng.random() < FLOOR_REDRAW_PROBABILITY:
            shared_floor[key] = _pick(rng, options)
        mats.floors[room_id] = shared_floor[key]
    return mats
