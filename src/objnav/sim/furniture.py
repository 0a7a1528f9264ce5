"""Composed meshes of the distractor categories (tables, cabinets, appliances, rugs ...).

Same frame as :mod:`objnav.sim.objects`: footprint centred on x = 0, back at y = 0,
front towards +y, standing on z = 0. Only names from
:data:`objnav.sim.categories.DISTRACTOR_CATEGORIES` are used.
"""

from __future__ import annotations

import numpy as np

from objnav.sim.materials import HouseMaterials
from objnav.sim.objects import SEGMENTS, TOP_HEADROOM_M, Item, legs, normalized
from objnav.sim.shapes import Part, box, cylinder

COUNTER_HEIGHT_RANGE_M = (0.86, 0.92)
COUNTER_DEPTH_M = 0.6
PANEL_T = 0.015
RUG_MIN_SIDE_M = 0.6
TALL_TOP_HEADROOM_M = 0.25
INSCRIBED = 0.7  # half side of the square that fits on a round top, per unit radius
LOW_SHELF_M = 1.3  # things stand on top of shelves lower than this  # cabinet doors and drawer fronts stand this far proud


def _doors(
    rng: np.random.Generator,
    w: float,
    d: float,
    z0: float,
    z1: float,
    color: np.ndarray,
    handle: np.ndarray,
    n: int | None = None,
) -> list[Part]:
    """Door panels with small handles on the front (y = d) of a carcass of width w."""
    n = max(1, round(w / 0.45)) if n is None else n
    dw = w / n
    parts = []
    for i in range(n):
        x0 = -w / 2 + i * dw
        parts.append(box((x0 + 0.008, d, z0 + 0.01), (x0 + dw - 0.008, d + PANEL_T, z1 - 0.01), color, rng))
        hx = x0 + (dw - 0.06 if i % 2 == 0 else 0.06)
        hz = z1 - 0.08 if z1 - z0 < 1.0 else (z0 + z1) / 2
        parts.append(box((hx - 0.01, d + PANEL_T, hz - 0.05), (hx + 0.01, d + PANEL_T + 0.02, hz + 0.05), handle, rng))
    return parts


def dining_table(
    rng: np.random.Generator, mats: HouseMaterials, width: float | None = None, depth: float | None = None
) -> Item:
    """A table top on four legs, or (square-ish sizes, sometimes) a round top on a pedestal."""
    w = rng.uniform(1.2, 2.0) if width is None else width
    d = rng.uniform(0.8, 1.0) if depth is None else depth
    h, t = rng.uniform(0.72, 0.77), rng.uniform(0.03, 0.05)
    wood = mats.color(rng, "wood")
    if abs(w - d) < 0.25 and rng.random() < 0.5:
        r = min(w, d) / 2.0
        parts = [
            cylinder((0.0, r), h - t, h, (r, r), None, wood, 12, rng),
            cylinder((0.0, r), 0.0, h - t, (0.05, 0.05), None, wood, 8, rng, bottom=False, top=False),
            cylinder((0.0, r), 0.0, 0.04, (r * 0.5, r * 0.5), None, wood, 8, rng, bottom=False),
        ]
        half = r * INSCRIBED
        return normalized("dining table", parts, support_height=h,
                          surfaces=[np.array([-half, r - half, h, half, r + half, h + TOP_HEADROOM_M])])
    else:
        parts = [box((-w / 2, 0.0, h - t), (w / 2, d, h), wood, rng)]
        parts += legs(rng, w, d, h - t, rng.uniform(0.05, 0.08), wood, round_legs=rng.random() < 0.3)
    return normalized("dining table", parts, support_height=h)


def desk(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A desk: top, side panel or legs, sometimes a drawer unit and a closed laptop."""
    w, d, h = rng.uniform(1.0, 1.6), rng.uniform(0.55, 0.75), rng.uniform(0.72, 0.76)
    t = 0.03
    wood = mats.color(rng, "wood")
    parts = [box((-w / 2, 0.0, h - t), (w / 2, d, h), wood, rng)]
    if rng.random() < 0.5:
        parts += legs(rng, w, d, h - t, 0.04, mats.color(rng, "metal"))
    else:
        for sx in (-1, 1):
            x_out = sx * w / 2
            parts.append(
                box(
                    (min(x_out, x_out - sx * 0.03), 0.0, 0.0),
                    (max(x_out, x_out - sx * 0.03), d, h - t),
                    wood,
                    rng,
                    bottom=False,
                )
            )
        if rng.random() < 0.6:
            dw = rng.uniform(0.35, 0.45)
            parts.append(
                box((w / 2 - 0.03 - dw, 0.05, 0.0), (w / 2 - 0.03, d - 0.04, h - t - 0.12), wood, rng, bottom=False)
            )
    return normalized("desk", parts, support_height=h)


def cabinet(rng: np.random.Generator, mats: HouseMaterials, kind: str = "low") -> Item:
    """A cabinet: ``low`` sideboard, ``tall`` wardrobe or ``tv`` stand, with doors."""
    if kind == "tall":
        w, d, h = rng.uniform(0.8, 1.6), rng.uniform(0.55, 0.62), rng.uniform(1.8, 2.1)
    elif kind == "tv":
        w, d, h = rng.uniform(1.2, 1.9), rng.uniform(0.38, 0.5), rng.uniform(0.4, 0.6)
    elif kind == "low":
        w, d, h = rng.uniform(0.8, 1.8), rng.uniform(0.4, 0.5), rng.uniform(0.55, 0.9)
    else:
        raise ValueError(f"cabinet kind must be low, tall or tv, got '{kind}'")
    body = mats.color(rng, "wood")
    front = body if rng.random() < 0.6 else mats.color(rng, "wood")
    z0 = 0.06 if kind != "tall" and rng.random() < 0.5 else 0.0
    parts = [box((-w / 2, 0.0, z0), (w / 2, d, h), body, rng, bottom=z0 > 0)]
    if z0 > 0:
        parts += legs(rng, w, d, z0, 0.04, mats.color(rng, "metal"))
    parts += _doors(rng, w, d, z0, h, front, mats.color(rng, "metal"))
    # Boxes go on top of a wardrobe, but below the lowest ceiling (2.4 m).
    top = [np.array([-w / 2, 0.0, h, w / 2, d, h + TALL_TOP_HEADROOM_M])] if kind == "tall" else None
    return normalized("cabinet", parts, support_height=h, surfaces=top)


def shelf(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """An open bookshelf: sides, back, boards and a few books."""
    w, d, h = rng.uniform(0.6, 1.2), rng.uniform(0.28, 0.4), rng.uniform(0.9, 2.0)
    t = 0.025
    wood = mats.color(rng, "wood")
    parts = [
        box((-w / 2, 0.0, 0.0), (-w / 2 + t, d, h), wood, rng, bottom=False),
        box((w / 2 - t, 0.0, 0.0), (w / 2, d, h), wood, rng, bottom=False),
        box((-w / 2 + t, 0.0, 0.0), (w / 2 - t, 0.012, h - t), wood, rng, bottom=False),
    ]
    n_boards = max(3, int(h / 0.38)) + 1
    gap = (h - t) / (n_boards - 1)
    for i in range(n_boards):
        z = min(i * gap, h - t)
        parts.append(box((-w / 2 + t, 0.012, z), (w / 2 - t, d, z + t), wood, rng, bottom=i > 0))
        if i == n_boards - 1:
            continue
        if rng.random() < 0.3:  # a board of storage boxes and ornaments instead of books
            for j in range(int(rng.integers(0, 3))):
                bw = min((w - 2 * t) / 2 - 0.02, rng.uniform(0.12, 0.3))
                x = -w / 2 + t + 0.01 + j * (w - 2 * t) / 2
                bh = min(gap - t - 0.02, rng.uniform(0.1, 0.25))
                parts.append(box((x, 0.03, z + t), (x + bw, d - 0.02, z + t + bh), rng.uniform(60, 220, size=3), rng,
                                 bottom=False))
            continue
        x = -w / 2 + t + rng.uniform(0.0, 0.1)
        for _ in range(int(rng.integers(1, 4))):
            bw = rng.uniform(0.08, 0.3)
            if x + bw > w / 2 - t - 0.01:
                break
            bh = min(gap - t - 0.02, rng.uniform(0.16, 0.28))
            book = rng.uniform(40, 220, size=3)
            parts.append(
                box((x, 0.03, z + t), (x + bw, d - rng.uniform(0.02, 0.08), z + t + bh), book, rng, bottom=False)
            )
            x += bw + rng.uniform(0.02, 0.15)
    return normalized("shelf", parts, support_height=h if h < LOW_SHELF_M else None)


def nightstand(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A bedside table with a drawer and, often, a lamp on it."""
    w, d, h = rng.uniform(0.4, 0.55), rng.uniform(0.35, 0.45), rng.uniform(0.45, 0.62)
    wood = mats.color(rng, "wood")
    parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h), wood, rng, bottom=False)]
    parts += _doors(rng, w, d, h * 0.55, h, mats.color(rng, "wood"), mats.color(rng, "metal"), n=1)
    return normalized("nightstand", parts, support_height=h)


def refrigerator(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A fridge: tall body, freezer split line and two handles."""
    w, d, h = rng.uniform(0.6, 0.9), rng.uniform(0.62, 0.75), rng.uniform(1.6, 1.95)
    body = mats.color(rng, "appliance")
    split = h * rng.uniform(0.6, 0.72)
    dark = np.clip(body * 0.55, 0, 255)
    metal = mats.color(rng, "metal")
    return normalized(
        "refrigerator",
        [
            box((-w / 2, 0.0, 0.0), (w / 2, d, h), body, rng, bottom=False),
            box((-w / 2 + 0.01, d, split - 0.005), (w / 2 - 0.01, d + 0.005, split + 0.005), dark, rng),
            box((w / 2 - 0.08, d, split - 0.45), (w / 2 - 0.06, d + 0.04, split - 0.1), metal, rng),
            box((w / 2 - 0.08, d, split + 0.08), (w / 2 - 0.06, d + 0.04, split + 0.3), metal, rng),
        ],
    )


def counter(
    rng: np.random.Generator, mats: HouseMaterials, width: float, height: float, top: np.ndarray, front: np.ndarray
) -> Item:
    """A run of base cabinets with a worktop slab (kitchen counter)."""
    d = COUNTER_DEPTH_M
    parts = [
        box((-width / 2, 0.0, 0.0), (width / 2, d - 0.02, height - 0.04), front * 0.9, rng, bottom=False),
        box((-width / 2, 0.0, height - 0.04), (width / 2, d, height), top, rng),
    ]
    parts += _doors(rng, width, d - 0.02, 0.1, height - 0.06, front, mats.color(rng, "metal"))
    return normalized("counter", parts, support_height=height)


def kitchen_sink(
    rng: np.random.Generator, mats: HouseMaterials, width: float, height: float, top: np.ndarray, front: np.ndarray
) -> Item:
    """A sink cabinet of counter height: basin let into the worktop and a tap."""
    d = COUNTER_DEPTH_M
    steel = np.array(mats.color(rng, "metal"))
    parts = [
        box((-width / 2, 0.0, 0.0), (width / 2, d - 0.02, height - 0.04), front * 0.9, rng, bottom=False),
        box((-width / 2, 0.0, height - 0.04), (width / 2, d, height), top, rng),
        box(
            (-width / 2 + 0.08, 0.12, height),
            (width / 2 - 0.08, d - 0.08, height + 0.004),
            np.clip(steel * 0.6, 0, 255),
            rng,
        ),
        box((-0.02, 0.03, height), (0.02, 0.07, height + 0.3), steel, rng),
        box((-0.015, 0.07, height + 0.26), (0.015, 0.25, height + 0.3), steel, rng),
    ]
    parts += _doors(rng, width, d - 0.02, 0.1, height - 0.06, front, mats.color(rng, "metal"), n=2)
    return normalized("sink", parts)


def bathroom_sink(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A vanity: cabinet, top, ceramic basin and tap; or a pedestal basin."""
    ceramic = mats.color(rng, "ceramic")
    steel = mats.color(rng, "metal")
    d = rng.uniform(0.42, 0.55)
    h = rng.uniform(0.8, 0.88)
    if rng.random() < 0.35:  # pedestal basin
        w = rng.uniform(0.5, 0.65)
        parts = [
            cylinder(
                (0.0, d * 0.45),
                0.0,
                h - 0.16,
                (0.09, 0.07),
                (0.11, 0.09),
                ceramic,
                SEGMENTS,
                rng,
                bottom=False,
                top=False,
            ),
            box((-w / 2, 0.0, h - 0.16), (w / 2, d, h), ceramic, rng),
        ]
    else:
        w = rng.uniform(0.55, 1.0)
        wood = mats.color(rng, "wood")
        parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h - 0.03), wood, rng, bottom=False)]
        parts += _doors(rng, w, d, 0.08, h - 0.05, wood, steel)
        parts.append(box((-w / 2, 0.0, h - 0.03), (w / 2, d + 0.02, h), ceramic, rng))
        parts.append(
            cylinder((0.0, d * 0.55), h, h + 0.12, (0.18, 0.14), (0.2, 0.16), ceramic, SEGMENTS, rng, bottom=False)
        )
        h += 0.0
    parts.append(box((-0.02, 0.02, h), (0.02, 0.06, h + 0.22), steel, rng))
    parts.append(box((-0.012, 0.06, h + 0.18), (0.012, 0.16, h + 0.21), steel, rng))
    return normalized("sink", parts)


def stove(rng: np.random.Generator, mats: HouseMaterials, height: float) -> Item:
    """A cooker of counter height: body, dark hob with four burners, oven door."""
    w, d = rng.uniform(0.6, 0.76), COUNTER_DEPTH_M
    body = mats.color(rng, "appliance")
    hob = np.array((32.0, 32.0, 34.0))
    parts = [
        box((-w / 2, 0.0, 0.0), (w / 2, d, height - 0.01), body, rng, bottom=False),
        box((-w / 2, 0.0, height - 0.01), (w / 2, d, height), hob, rng),
        box((-w / 2 + 0.05, d, 0.12), (w / 2 - 0.05, d + 0.01, height - 0.2), np.clip(body * 0.5, 0, 255), rng),
        box(
            (-w / 2 + 0.08, d + 0.01, height - 0.26),
            (w / 2 - 0.08, d + 0.035, height - 0.24),
            mats.color(rng, "metal"),
            rng,
        ),
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            r = rng.uniform(0.07, 0.1)
            parts.append(
                cylinder(
                    (sx * w / 4, d / 2 + sy * d / 4),
                    height,
                    height + 0.012,
                    (r, r),
                    None,
                    (70, 70, 74),
                    8,
                    rng,
                    bottom=False,
                )
            )
    return normalized("stove", parts)


def bathtub(rng: np.random.Generator, mats: HouseMaterials, length: float | None = None) -> Item:
    """A built-in tub, long side along x: floor block, four rims and a tap."""
    length = rng.uniform(1.5, 1.8) if length is None else length
    w, h = rng.uniform(0.7, 0.85), rng.uniform(0.5, 0.6)
    rim = rng.uniform(0.07, 0.1)
    ceramic = mats.color(rng, "ceramic")
    x0, x1 = -length / 2, length / 2
    parts = [
        box((x0, 0.0, 0.0), (x1, w, 0.15), ceramic, rng, bottom=False),
        box((x0, 0.0, 0.15), (x1, rim, h), ceramic, rng),
        box((x0, w - rim, 0.15), (x1, w, h), ceramic, rng),
        box((x0, rim, 0.15), (x0 + rim, w - rim, h), ceramic, rng),
        box((x1 - rim, rim, 0.15), (x1, w - rim, h), ceramic, rng),
        box((x1 - rim * 0.8, w / 2 - 0.02, h), (x1 - rim * 0.2, w / 2 + 0.02, h + 0.18), mats.color(rng, "metal"), rng),
    ]
    return normalized("bathtub", parts)


def rug(rng: np.random.Generator, mats: HouseMaterials, max_w: float = 3.0, max_d: float = 2.2) -> Item:
    """A flat rug with a border: low enough (2 cm) that the robot drives over it."""
    w = min(rng.uniform(1.2, 2.6), max_w)
    d = max(min(rng.uniform(0.8, 1.9), max_d, w), RUG_MIN_SIDE_M)
    w = max(w, d)
    outer, inner = mats.color(rng, "rug"), mats.color(rng, "rug")
    b = min(rng.uniform(0.05, 0.15), d / 4)
    parts = [
        box((-w / 2, 0.0, 0.0), (w / 2, d, 0.01), outer, rng, bottom=False),
        box((-w / 2 + b, b, 0.01), (w / 2 - b, d - b, 0.013), inner, rng, bottom=False),
    ]
    return normalized("rug", parts)
