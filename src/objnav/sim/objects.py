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
from objnav.sim.shapes import Part, aabb_of, blob, box, cylinder, moved

# Panel centre height of a wall-mounted tv (SPEC: 1.0-1.8 m).
TV_WALL_CENTER_RANGE_M = (1.0, 1.8)
TV_WALL_TYPICAL_TOP_M = 1.5  # panel centres are drawn up to here: higher looks odd
TV_WIDTH_RANGE_M = (0.8, 1.45)
TV_ASPECT = 9.0 / 16.0
SEGMENTS = 10  # low-poly cylinders: 8-12 segments


@dataclass
class Item:
    """One object instance as parts in its own frame (see module docstring)."""

    category: str
    parts: list[Part]
    # Height of a flat top something else may stand on (a tv on a cabinet), if any.
    support_height: float | None = None
    _bounds: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def aabb(self) -> np.ndarray:
        """Bounds (xmin, ymin, zmin, xmax, ymax, zmax); parts are never changed after building."""
        if self._bounds is None:
            self._bounds = aabb_of(self.parts)
        return self._bounds


def normalized(category: str, parts: list[Part], support_height: float | None = None) -> Item:
    """Shift parts so the footprint is centred on x = 0 and starts at y = 0."""
    bb = aabb_of(parts)
    offset = np.array([-(bb[0] + bb[3]) / 2.0, -bb[1], 0.0])
    return Item(category, [moved(p, 0, offset) for p in parts], support_height)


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


def chair(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A dining/desk chair: seat, back and four legs."""
    w, d = rng.uniform(0.42, 0.52), rng.uniform(0.42, 0.52)
    seat_h, seat_t = rng.uniform(0.42, 0.48), rng.uniform(0.04, 0.07)
    back_h, back_t = rng.uniform(0.35, 0.5), rng.uniform(0.03, 0.06)
    frame = mats.color(rng, "wood" if rng.random() < 0.7 else "metal")
    cushion = mats.color(rng, "fabric") if rng.random() < 0.5 else frame
    leg = rng.uniform(0.03, 0.05)
    parts = legs(rng, w, d, seat_h - seat_t, leg, frame, round_legs=rng.random() < 0.3)
    parts.append(box((-w / 2, 0.0, seat_h - seat_t), (w / 2, d, seat_h), cushion, rng))
    parts.append(
        box((-w / 2, 0.0, seat_h), (w / 2, back_t, seat_h + back_h), cushion if rng.random() < 0.5 else frame, rng)
    )
    return normalized("chair", parts)


def office_chair(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A swivel chair: round base, column, seat and back (counts as a chair)."""
    w, d = rng.uniform(0.46, 0.56), rng.uniform(0.46, 0.54)
    seat_h = rng.uniform(0.44, 0.52)
    metal, fabric = mats.color(rng, "metal"), mats.color(rng, "fabric")
    r_base = max(w, d) / 2.0
    cy = d / 2.0
    parts = [
        cylinder(
            (0.0, cy), 0.0, 0.06, (r_base, r_base), (r_base * 0.9, r_base * 0.9), metal, SEGMENTS, rng, bottom=False
        ),
        cylinder((0.0, cy), 0.06, seat_h - 0.07, (0.03, 0.03), None, metal, 8, rng, bottom=False, top=False),
        box((-w / 2, 0.0, seat_h - 0.07), (w / 2, d, seat_h), fabric, rng),
        box((-w / 2 + 0.03, 0.0, seat_h + 0.05), (w / 2 - 0.03, 0.06, seat_h + rng.uniform(0.4, 0.55)), fabric, rng),
        box((-0.03, 0.0, seat_h), (0.03, 0.04, seat_h + 0.05), metal, rng),
    ]
    return normalized("chair", parts)


def couch(rng: np.random.Generator, mats: HouseMaterials, width: float | None = None, category: str = "couch") -> Item:
    """A sofa (or, narrow, an armchair): base, seat cushions, back and two arms."""
    w = rng.uniform(1.6, 2.4) if width is None else width
    d = rng.uniform(0.8, 0.98) if category == "couch" else rng.uniform(0.72, 0.88)
    seat_h, back_top = rng.uniform(0.40, 0.46), rng.uniform(0.75, 0.92)
    arm_w, arm_h = rng.uniform(0.1, 0.2), rng.uniform(0.55, 0.66)
    back_t, cushion_t = rng.uniform(0.15, 0.25), rng.uniform(0.1, 0.14)
    fabric = mats.color(rng, "fabric")
    feet_h = 0.08 if rng.random() < 0.6 else 0.0
    base_top = seat_h - cushion_t
    parts = []
    if feet_h > 0:
        parts += legs(rng, w, d, feet_h, 0.05, mats.color(rng, "wood"))
    parts.append(box((-w / 2, 0.0, feet_h), (w / 2, d, base_top), fabric, rng, bottom=feet_h > 0))
    parts.append(box((-w / 2 + arm_w, 0.0, base_top), (w / 2 - arm_w, back_t, back_top), fabric, rng))
    for sx in (-1, 1):
        x_in, x_out = sx * (w / 2 - arm_w), sx * w / 2
        parts.append(box((min(x_in, x_out), 0.0, base_top), (max(x_in, x_out), d, arm_h), fabric, rng))
    inner = w - 2 * arm_w
    n_cush = 1 if inner < 0.9 else (2 if inner < 1.6 else 3)
    cw = inner / n_cush
    tone = np.clip(fabric * rng.uniform(0.92, 1.08), 0, 255)
    for i in range(n_cush):
        x0 = -inner / 2 + i * cw
        parts.append(box((x0 + 0.005, back_t, base_top), (x0 + cw - 0.005, d, seat_h), tone, rng))
    return normalized(category, parts)


def armchair(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """An upholstered armchair: a one-seat couch, labelled chair."""
    return couch(rng, mats, width=rng.uniform(0.72, 0.95), category="chair")


def bed(rng: np.random.Generator, mats: HouseMaterials, double: bool | None = None) -> Item:
    """A bed: headboard, frame, mattress, blanket and one or two pillows; head at y = 0."""
    double = rng.random() < 0.7 if double is None else double
    w = rng.uniform(1.4, 1.9) if double else rng.uniform(0.9, 1.05)
    length = rng.uniform(1.95, 2.15)
    hb_t, hb_h = rng.uniform(0.05, 0.09), rng.uniform(0.9, 1.25)
    frame_z0 = 0.1 if rng.random() < 0.5 else 0.0
    frame_top = frame_z0 + rng.uniform(0.18, 0.3)
    mat_top = frame_top + rng.uniform(0.18, 0.26)
    wood, linen = mats.color(rng, "wood"), mats.color(rng, "linen")
    blanket = mats.color(rng, "fabric") if rng.random() < 0.5 else mats.color(rng, "linen")
    parts = [box((-w / 2, 0.0, 0.0), (w / 2, hb_t, hb_h), wood, rng, bottom=False)]
    if frame_z0 > 0:
        parts += legs(rng, w, length - hb_t, frame_z0, 0.06, wood, y0=hb_t)
    parts.append(box((-w / 2, hb_t, frame_z0), (w / 2, length, frame_top), wood, rng, bottom=frame_z0 > 0))
    parts.append(
        box((-w / 2 + 0.03, hb_t + 0.02, frame_top), (w / 2 - 0.03, length - 0.03, mat_top), (240, 240, 236), rng)
    )
    blanket_y0 = hb_t + (length - hb_t) * rng.uniform(0.3, 0.45)
    parts.append(
        box((-w / 2 + 0.01, blanket_y0, mat_top - 0.1), (w / 2 - 0.01, length - 0.01, mat_top + 0.025), blanket, rng)
    )
    n_pillows = 2 if double and rng.random() < 0.8 else 1
    pw = min(rng.uniform(0.5, 0.7), (w - 0.12) / n_pillows - 0.04)
    for i in range(n_pillows):
        cx = 0.0 if n_pillows == 1 else (-1 + 2 * i) * (w / 4)
        parts.append(
            box(
                (cx - pw / 2, hb_t + 0.05, mat_top),
                (cx + pw / 2, hb_t + 0.05 + rng.uniform(0.32, 0.4), mat_top + rng.uniform(0.1, 0.14)),
                linen,
                rng,
            )
        )
    return normalized("bed", parts)


def toilet(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A toilet: tank against the wall, pedestal, oval bowl and seat."""
    ceramic = mats.color(rng, "ceramic")
    tank_w, tank_d = rng.uniform(0.36, 0.46), rng.uniform(0.16, 0.22)
    tank_z0, tank_top = rng.uniform(0.36, 0.42), rng.uniform(0.72, 0.84)
    rx, ry = rng.uniform(0.17, 0.2), rng.uniform(0.22, 0.26)
    bowl_top = rng.uniform(0.37, 0.41)
    cy = tank_d + ry - 0.04
    seat = ceramic if rng.random() < 0.7 else mats.color(rng, "wood")
    parts = [
        box((-tank_w / 2, 0.0, tank_z0), (tank_w / 2, tank_d, tank_top), ceramic, rng),
        box((-0.12, 0.0, 0.0), (0.12, tank_d + 0.06, tank_z0), ceramic, rng, bottom=False),
        cylinder(
            (0.0, cy),
            0.0,
            bowl_top * 0.55,
            (rx * 0.6, ry * 0.6),
            (rx * 0.7, ry * 0.7),
            ceramic,
            SEGMENTS,
            rng,
            bottom=False,
            top=False,
        ),
        cylinder(
            (0.0, cy),
            bowl_top * 0.55,
            bowl_top,
            (rx * 0.75, ry * 0.75),
            (rx, ry),
            ceramic,
            SEGMENTS,
            rng,
            bottom=True,
            top=False,
        ),
        cylinder((0.0, cy), bowl_top, bowl_top + 0.03, (rx, ry), None, seat, SEGMENTS, rng, bottom=False),
        box((-0.04, tank_d * 0.3, tank_top), (0.04, tank_d * 0.7, tank_top + 0.015), mats.color(rng, "metal"), rng),
    ]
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


def tv_on_stand(rng: np.random.Generator, max_width: float = 10.0) -> Item:
    """A flat tv on a foot, standing on a cabinet or table (z = 0 is the top it stands on)."""
    width = min(rng.uniform(*TV_WIDTH_RANGE_M), max_width)
    height = width * TV_ASPECT + 0.02
    base_w, base_d, base_t = width * rng.uniform(0.25, 0.4), rng.uniform(0.18, 0.24), 0.02
    neck_h = rng.uniform(0.05, 0.1)
    y_panel = base_d / 2.0 - 0.025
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


def potted_plant(rng: np.random.Generator, mats: HouseMaterials, tall: bool | None = None) -> Item:
    """A pot (tapered cylinder with soil) and foliage clumps; tall plants get a stem."""
    tall = rng.random() < 0.4 if tall is None else tall
    r0 = rng.uniform(0.1, 0.2)
    r1 = r0 * rng.uniform(1.1, 1.3)
    pot_h = rng.uniform(0.22, 0.45)
    pot = mats.color(rng, "pot")
    parts = [
        cylinder((0.0, 0.0), 0.0, pot_h, (r0, r0), (r1, r1), pot, SEGMENTS, rng, bottom=False, top=False),
        cylinder(
            (0.0, 0.0), pot_h - 0.04, pot_h - 0.03, (r1 * 0.95, r1 * 0.95), None, SOIL_RGB, SEGMENTS, rng, bottom=False
        ),
    ]
    green = mats.color(rng, "plant")
    z = pot_h
    if tall:
        stem_h = rng.uniform(0.4, 0.9)
        parts.append(box((-0.015, -0.015, pot_h - 0.03), (0.015, 0.015, pot_h + stem_h), (92, 70, 48), rng))
        z = pot_h + stem_h * 0.6
    n_clumps = int(rng.integers(3, 6))
    spread = r1 * (1.3 if tall else 1.0)
    for _ in range(n_clumps):
        rad = spread * rng.uniform(0.6, 1.0)
        cx, cy = rng.uniform(-spread * 0.5, spread * 0.5, size=2)
        cz = z + rad * 0.8 + rng.uniform(0.0, spread * (1.5 if tall else 1.0))
        shade = np.clip(green * rng.uniform(0.8, 1.15), 0, 255)
        parts.append(blob((cx, cy, cz), (rad, rad, rad * rng.uniform(0.8, 1.3)), shade, rng))
    return normalized("potted plant", parts)
