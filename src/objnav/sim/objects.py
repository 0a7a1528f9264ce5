"""Composed meshes of the six goal categories: chair, couch, potted plant, bed, toilet, tv.

Every builder returns an :class:`Item` in its own frame: the footprint is centred on
x = 0, the back is at y = 0 (the side that goes against a wall) and the front faces +y;
z = 0 is the floor it stands on. Sizes are drawn from real-world ranges and colours from
the house's :class:`~objnav.sim.materials.HouseMaterials`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from objnav.sim.materials import SCREEN_RGB, SOIL_RGB, TV_BEZEL_RGB, HouseMaterials
from objnav.sim.shapes import Part, aabb_of, bar, blob, box, cylinder, moved
from objnav.sim.textures import tinted

# Panel centre height of a wall-mounted tv (SPEC: 1.0-1.8 m).
TV_WALL_CENTER_RANGE_M = (1.0, 1.8)
TV_WALL_TYPICAL_TOP_M = 1.5  # panel centres are drawn up to here: higher looks odd
TV_WIDTH_RANGE_M = (0.8, 1.45)
TV_ASPECT = 9.0 / 16.0
SEGMENTS = 10  # low-poly cylinders: 8-12 segments
TOP_HEADROOM_M = 0.45  # how tall a thing standing on a table or cabinet top may be
BED_SHAPES = ("framed", "platform", "bunk")
TOILET_SHAPES = ("tank", "wall-hung")
TV_SHAPES = ("wall", "stand", "feet")
PLANT_SHAPES = ("clumps", "tree", "fronds", "column")
POT_SHAPES = ("round", "square", "bowl")


@dataclass
class Item:
    """One object instance as parts in its own frame (see module docstring)."""

    category: str
    parts: list[Part]
    # Height of a flat top something else may stand on (a tv on a cabinet), if any.
    support_height: float | None = None
    # Where small things may stand on it, as boxes (x0, y0, z, x1, y1, z + headroom) in its
    # frame; empty with a support height means its whole top (see :meth:`support_boxes`).
    surfaces: list[np.ndarray] = field(default_factory=list)
    _bounds: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def aabb(self) -> np.ndarray:
        """Bounds (xmin, ymin, zmin, xmax, ymax, zmax); parts are never changed after building."""
        if self._bounds is None:
            self._bounds = aabb_of(self.parts)
        return self._bounds

    def support_boxes(self) -> list[np.ndarray]:
        """Surfaces small objects may stand on (the top by default, with TOP_HEADROOM_M above it)."""
        if self.surfaces or self.support_height is None:
            return list(self.surfaces)
        bb = self.aabb()
        z = float(self.support_height)
        return [np.array([bb[0], bb[1], z, bb[3], bb[4], z + TOP_HEADROOM_M])]


def normalized(category: str, parts: list[Part], support_height: float | None = None,
               surfaces: list[np.ndarray] | None = None, ground: bool = False) -> Item:
    """Shift parts (and surfaces) so the footprint is centred on x = 0 and starts at y = 0.

    Lumpy parts (blobs) that dip below z = 0 lift the whole item onto the floor; ``ground``
    also lowers one whose lowest point is above it (a ball rests on what it stands on).
    """
    bb = aabb_of(parts)
    offset = np.array([-(bb[0] + bb[3]) / 2.0, -bb[1], -bb[2] if ground else max(0.0, -bb[2])])
    if support_height is not None:
        support_height += offset[2]
    shifted = [np.asarray(s, dtype=np.float64) + np.concatenate([offset, offset]) for s in surfaces or []]
    return Item(category, [moved(p, 0, offset) for p in parts], support_height, shifted)


def legs(
    rng: np.random.Generator,
    w: float,
    d: float,
    height: float,
    size: float,
    color: np.ndarray,
    y0: float = 0.0,
    round_legs: bool = False,
) -> list[Part]:
    """Four legs under a w x d top whose back edge is at ``y0``."""
    out = []
    for sx in (-1, 1):
        for sy in (0, 1):
            cx = sx * (w / 2.0 - size / 2.0 - 0.01)
            cy = y0 + size / 2.0 + 0.01 + sy * (d - size - 0.02)
            if round_legs:
                out.append(
                    cylinder((cx, cy), 0.0, height, (size / 2, size / 2), None, color, 8, rng, bottom=False, top=False)
                )
            else:
                out.append(
                    box(
                        (cx - size / 2, cy - size / 2, 0.0),
                        (cx + size / 2, cy + size / 2, height),
                        color,
                        rng,
                        bottom=False,
                    )
                )
    return out


def bed(rng: np.random.Generator, mats: HouseMaterials, double: bool | None = None, shape: str | None = None) -> Item:
    """A bed of one of :data:`BED_SHAPES`: head at y = 0, headboard, frame, mattress, blanket, pillows.

    ``double`` picks the width (None: random; a bunk bed is always single).
    """
    shape = shape or BED_SHAPES[int(rng.integers(len(BED_SHAPES)))]
    if shape not in BED_SHAPES:
        raise ValueError(f"unknown bed shape '{shape}' (shapes: {', '.join(BED_SHAPES)})")
    double = (rng.random() < 0.7 if double is None else double) and shape != "bunk"
    w = rng.uniform(1.4, 1.9) if double else rng.uniform(0.9, 1.05)
    length = rng.uniform(1.95, 2.15)
    hb_t, hb_h = rng.uniform(0.05, 0.09), rng.uniform(0.9, 1.25)
    frame_z0 = 0.1 if rng.random() < 0.5 and shape == "framed" else 0.0
    frame_top = frame_z0 + (rng.uniform(0.12, 0.2) if shape == "platform" else rng.uniform(0.18, 0.3))
    wood = mats.color(rng, "wood")
    parts = []
    if shape != "platform" or rng.random() < 0.5:
        parts.append(box((-w / 2, 0.0, 0.0), (w / 2, hb_t, hb_h), wood, rng, bottom=False))
    if frame_z0 > 0:
        parts += legs(rng, w, length - hb_t, frame_z0, 0.06, wood, y0=hb_t)
    parts.append(box((-w / 2, hb_t, frame_z0), (w / 2, length, frame_top), wood, rng, bottom=frame_z0 > 0))
    parts += _bedding(rng, mats, w, hb_t, length, frame_top, double)
    if shape == "framed" and rng.random() < 0.6:  # a footboard
        parts.append(box((-w / 2, length, 0.0), (w / 2, length + hb_t, frame_top + 0.3), wood, rng, bottom=False))
    if shape == "bunk":  # a second bunk above on four posts, and a ladder at the foot
        upper = rng.uniform(1.2, 1.4)
        for sx in (-1, 1):
            for y in (hb_t, length - 0.06):
                x0 = sx * w / 2 - (0.06 if sx > 0 else 0.0)
                parts.append(box((x0, y, frame_top), (x0 + 0.06, y + 0.06, upper + 0.35), wood, rng))
        parts.append(box((-w / 2, hb_t, upper - 0.12), (w / 2, length, upper), wood, rng))
        parts += _bedding(rng, mats, w, hb_t, length, upper, False)
        for side in (-1, 1):
            parts.append(box((-w / 2 + 0.06, hb_t if side < 0 else length - 0.03, upper + 0.2),
                             (w / 2 - 0.06, hb_t + 0.03 if side < 0 else length, upper + 0.3), wood, rng))
    return normalized("bed", parts)


def _bedding(rng: np.random.Generator, mats: HouseMaterials, w: float, y0: float, length: float, z: float,
             double: bool) -> list[Part]:
    """Mattress, blanket and one or two pillows on a frame whose top is at ``z``."""
    mat_top = z + rng.uniform(0.16, 0.26)
    linen = mats.color(rng, "linen")
    blanket = mats.color(rng, "fabric") if rng.random() < 0.5 else mats.color(rng, "linen")
    parts = [box((-w / 2 + 0.03, y0 + 0.02, z), (w / 2 - 0.03, length - 0.03, mat_top), tinted((240, 240, 236), "fabric"), rng)]
    blanket_y0 = y0 + (length - y0) * rng.uniform(0.3, 0.45)
    parts.append(box((-w / 2 + 0.01, blanket_y0, mat_top - 0.1), (w / 2 - 0.01, length - 0.01, mat_top + 0.025), blanket, rng))
    n_pillows = 2 if double and rng.random() < 0.8 else 1
    pw = min(rng.uniform(0.5, 0.7), (w - 0.12) / n_pillows - 0.04)
    for i in range(n_pillows):
        cx = 0.0 if n_pillows == 1 else (-1 + 2 * i) * (w / 4)
        parts.append(box((cx - pw / 2, y0 + 0.05, mat_top),
                         (cx + pw / 2, y0 + 0.05 + rng.uniform(0.32, 0.4), mat_top + rng.uniform(0.1, 0.14)), linen, rng))
    return parts


def toilet(rng: np.random.Generator, mats: HouseMaterials, shape: str | None = None) -> Item:
    """A toilet: with a tank against the wall on a pedestal, or wall-hung with a flush plate."""
    shape = shape or TOILET_SHAPES[int(rng.integers(len(TOILET_SHAPES)))]
    if shape not in TOILET_SHAPES:
        raise ValueError(f"unknown toilet shape '{shape}' (shapes: {', '.join(TOILET_SHAPES)})")
    ceramic = mats.color(rng, "ceramic")
    rx, ry = rng.uniform(0.17, 0.2), rng.uniform(0.22, 0.26)
    bowl_top = rng.uniform(0.37, 0.41)
    seat = ceramic if rng.random() < 0.7 else mats.color(rng, "wood")
    metal = mats.color(rng, "metal")
    if shape == "tank":
        tank_w, tank_d = rng.uniform(0.36, 0.46), rng.uniform(0.16, 0.22)
        tank_z0, tank_top = rng.uniform(0.36, 0.42), rng.uniform(0.72, 0.84)
        cy = tank_d + ry - 0.04
        parts = [
            box((-tank_w / 2, 0.0, tank_z0), (tank_w / 2, tank_d, tank_top), ceramic, rng),
            box((-0.12, 0.0, 0.0), (0.12, tank_d + 0.06, tank_z0), ceramic, rng, bottom=False),
            cylinder((0.0, cy), 0.0, bowl_top * 0.55, (rx * 0.6, ry * 0.6), (rx * 0.7, ry * 0.7), ceramic, SEGMENTS,
                     rng, bottom=False, top=False),
            box((-0.04, tank_d * 0.3, tank_top), (0.04, tank_d * 0.7, tank_top + 0.015), metal, rng),
        ]
        bowl_z0 = bowl_top * 0.55
    else:  # wall-hung: the cistern is in the wall, a plate shows where
        cy = 0.08 + ry
        bowl_z0 = bowl_top - rng.uniform(0.2, 0.26)
        parts = [
            box((-0.14, 0.0, bowl_z0), (0.14, 0.1, bowl_top), ceramic, rng),
            box((-0.12, 0.0, bowl_top + 0.35), (0.12, 0.015, bowl_top + 0.5), metal, rng),
        ]
    parts.append(cylinder((0.0, cy), bowl_z0, bowl_top, (rx * 0.75, ry * 0.75), (rx, ry), ceramic, SEGMENTS, rng,
                          bottom=True, top=False))
    parts.append(cylinder((0.0, cy), bowl_top, bowl_top + 0.03, (rx, ry), None, seat, SEGMENTS, rng, bottom=False))
    return normalized("toilet", parts)


def _tv_panel(rng: np.random.Generator, y0: float, z_center: float, width: float) -> list[Part]:
    """Bezel box and slightly proud screen, front at +y."""
    height = width * TV_ASPECT + 0.02
    t = rng.uniform(0.03, 0.06)
    z0, z1 = z_center - height / 2.0, z_center + height / 2.0
    bezel = 0.015
    return [
        box((-width / 2, y0, z0), (width / 2, y0 + t, z1), TV_BEZEL_RGB, rng),
        box(
            (-width / 2 + bezel, y0 + t, z0 + bezel),
            (width / 2 - bezel, y0 + t + 0.004, z1 - bezel),
            SCREEN_RGB,
            rng,
            jitter=1.5,
        ),
    ]


def tv_on_stand(rng: np.random.Generator, max_width: float = 10.0, feet: bool | None = None) -> Item:
    """A flat tv standing on a cabinet or table (z = 0 is the top it stands on).

    On a central foot and neck, or (``feet``) on two splayed feet near its ends.
    """
    width = min(rng.uniform(*TV_WIDTH_RANGE_M), max_width)
    height = width * TV_ASPECT + 0.02
    base_d, base_t = rng.uniform(0.18, 0.24), 0.02
    neck_h = rng.uniform(0.05, 0.1)
    y_panel = base_d / 2.0 - 0.025
    feet = rng.random() < 0.4 if feet is None else feet
    if feet:
        parts = []
        for sx in (-1, 1):
            x = sx * width * rng.uniform(0.35, 0.42)
            parts.append(box((x - 0.02, 0.0, 0.0), (x + 0.02, base_d, base_t), TV_BEZEL_RGB, rng))
            parts.append(box((x - 0.015, y_panel - 0.02, base_t), (x + 0.015, y_panel, base_t + neck_h + 0.05),
                             TV_BEZEL_RGB, rng))
    else:
        base_w = width * rng.uniform(0.25, 0.4)
        parts = [
            box((-base_w / 2, 0.0, 0.0), (base_w / 2, base_d, base_t), TV_BEZEL_RGB, rng),
            box((-0.04, y_panel - 0.02, base_t), (0.04, y_panel, base_t + neck_h + 0.05), TV_BEZEL_RGB, rng),
        ]
    parts += _tv_panel(rng, y_panel, base_t + neck_h + height / 2.0, width)
    return normalized("tv", parts)


def tv_on_wall(rng: np.random.Generator, max_width: float = 10.0) -> Item:
    """A flat tv on a wall bracket; back against the wall, panel centre at 1.0-1.8 m."""
    width = min(rng.uniform(*TV_WIDTH_RANGE_M), max_width)
    height = width * TV_ASPECT + 0.02
    lo, hi = TV_WALL_CENTER_RANGE_M
    z_center = rng.uniform(max(lo, height / 2 + 0.75), min(hi, TV_WALL_TYPICAL_TOP_M))
    parts = [
        box(
            (-width * 0.2, 0.0, z_center - height * 0.3),
            (width * 0.2, 0.03, z_center + height * 0.3),
            TV_BEZEL_RGB,
            rng,
        )
    ]
    parts += _tv_panel(rng, 0.03, z_center, width)
    return normalized("tv", parts)


def _pot(rng: np.random.Generator, mats: HouseMaterials, shape: str) -> tuple[list[Part], float, float]:
    """A pot of one of :data:`POT_SHAPES` with soil; returns parts, its top height and radius."""
    pot = mats.color(rng, "pot")
    if shape == "square":
        half, h = rng.uniform(0.1, 0.22), rng.uniform(0.25, 0.55)
        parts = [box((-half, -half, 0.0), (half, half, h), pot, rng, bottom=False),
                 box((-half * 0.92, -half * 0.92, h - 0.03), (half * 0.92, half * 0.92, h - 0.02), SOIL_RGB, rng)]
        return parts, h, half
    if shape == "bowl":
        r, h = rng.uniform(0.16, 0.28), rng.uniform(0.12, 0.2)
        parts = [cylinder((0.0, 0.0), 0.0, h, (r * 0.55, r * 0.55), (r, r), pot, SEGMENTS, rng, bottom=False, top=False),
                 cylinder((0.0, 0.0), h - 0.03, h - 0.02, (r * 0.95, r * 0.95), None, SOIL_RGB, SEGMENTS, rng,
                          bottom=False)]
        return parts, h, r
    r0 = rng.uniform(0.1, 0.2)
    r1, h = r0 * rng.uniform(1.1, 1.3), rng.uniform(0.22, 0.45)
    parts = [cylinder((0.0, 0.0), 0.0, h, (r0, r0), (r1, r1), pot, SEGMENTS, rng, bottom=False, top=False),
             cylinder((0.0, 0.0), h - 0.04, h - 0.03, (r1 * 0.95, r1 * 0.95), None, SOIL_RGB, SEGMENTS, rng,
                      bottom=False)]
    return parts, h, r1


def potted_plant(rng: np.random.Generator, mats: HouseMaterials, shape: str | None = None,
                 pot: str | None = None) -> Item:
    """A pot (:data:`POT_SHAPES`) and foliage (:data:`PLANT_SHAPES`): leafy clumps, a small tree
    on a stem, a fan of long fronds, or a tall column of foliage."""
    shape = shape or PLANT_SHAPES[int(rng.integers(len(PLANT_SHAPES)))]
    if shape not in PLANT_SHAPES:
        raise ValueError(f"unknown plant shape '{shape}' (shapes: {', '.join(PLANT_SHAPES)})")
    parts, z, spread = _pot(rng, mats, pot or POT_SHAPES[int(rng.integers(len(POT_SHAPES)))])
    green = mats.color(rng, "plant")

    def leaf_shade() -> np.ndarray:
        return np.clip(green * rng.uniform(0.8, 1.15), 0, 255)

    if shape == "fronds":
        n = int(rng.integers(5, 9))
        reach, rise = spread * rng.uniform(1.6, 2.6), rng.uniform(0.35, 0.8)
        for k in range(n):
            a = 2 * np.pi * k / n + rng.uniform(-0.3, 0.3)
            tip = (reach * np.cos(a), reach * np.sin(a))
            lift = rise * rng.uniform(0.6, 1.0)
            parts.append(bar((0.0, 0.0), tip, rng.uniform(0.03, 0.06), z + lift * 0.7, z + lift, leaf_shade(), rng))
        parts.append(blob((0.0, 0.0, z + 0.1), (spread * 0.6, spread * 0.6, 0.15), leaf_shade(), rng))
        return normalized("potted plant", parts)
    if shape == "tree":
        stem_h = rng.uniform(0.5, 1.1)
        parts.append(box((-0.015, -0.015, z - 0.03), (0.015, 0.015, z + stem_h), (92, 70, 48), rng))
        z, spread = z + stem_h * 0.75, spread * 1.4
    n_clumps = int(rng.integers(3, 6))
    for i in range(n_clumps):
        rad = spread * rng.uniform(0.6, 1.0)
        if shape == "column":  # stacked clumps, a tall narrow plant (snake plant, ficus)
            cx, cy = rng.uniform(-spread * 0.2, spread * 0.2, size=2)
            cz = z + rad * 0.7 + i * rad * rng.uniform(0.9, 1.3)
            radii = (rad * 0.7, rad * 0.7, rad * 1.2)
        else:
            cx, cy = rng.uniform(-spread * 0.5, spread * 0.5, size=2)
            cz = z + rad * 0.8 + rng.uniform(0.0, spread * (1.5 if shape == "tree" else 1.0))
            radii = (rad, rad, rad * rng.uniform(0.8, 1.3))
        parts.append(blob((cx, cy, cz), radii, leaf_shade(), rng))
    return normalized("potted plant", parts)
