"""Seats: the goal categories chair and couch in several shapes, and the look-alikes.

Real chairs are dining chairs, slat-backs, swivel office chairs on a five-star base,
upholstered armchairs and cantilever chairs; real couches are two- or three-seaters,
L-shaped sectionals and armless loveseats. Stools, benches and ottomans (non-goal
categories) sit near them, as they do in homes, and are what a detector confuses them with.
Same frame as :mod:`objnav.sim.objects`: footprint centred on x = 0, back at y = 0,
front towards +y, standing on z = 0.
"""

from __future__ import annotations

import math

import numpy as np

from objnav.sim.materials import HouseMaterials
from objnav.sim.objects import SEGMENTS, Item, legs, normalized
from objnav.sim.shapes import Part, bar, box, cylinder

CHAIR_SHAPES = ("dining", "slat", "office", "armchair", "cantilever")
COUCH_SHAPES = ("sofa", "sectional", "armless")
STAR_SPOKES = 5
SLATS_RANGE = (2, 5)


def _seat_and_legs(rng: np.random.Generator, mats: HouseMaterials, w: float, d: float, seat_h: float,
                   frame: np.ndarray, cushion: np.ndarray) -> list[Part]:
    seat_t = rng.uniform(0.04, 0.07)
    parts = legs(rng, w, d, seat_h - seat_t, rng.uniform(0.03, 0.05), frame, round_legs=rng.random() < 0.3)
    parts.append(box((-w / 2, 0.0, seat_h - seat_t), (w / 2, d, seat_h), cushion, rng))
    return parts


def chair(rng: np.random.Generator, mats: HouseMaterials, shape: str | None = None) -> Item:
    """A chair of one of :data:`CHAIR_SHAPES` (random when ``shape`` is None)."""
    shape = shape or CHAIR_SHAPES[int(rng.integers(len(CHAIR_SHAPES)))]
    if shape == "office":
        return office_chair(rng, mats)
    if shape == "armchair":
        return couch(rng, mats, width=rng.uniform(0.72, 0.95), category="chair", shape="sofa")
    w, d = rng.uniform(0.42, 0.52), rng.uniform(0.42, 0.52)
    seat_h, back_h = rng.uniform(0.42, 0.48), rng.uniform(0.35, 0.5)
    frame = mats.color(rng, "wood" if rng.random() < 0.7 else "metal")
    cushion = mats.color(rng, "fabric") if rng.random() < 0.5 else frame
    if shape == "cantilever":
        return _cantilever(rng, mats, w, d, seat_h, back_h, cushion)
    parts = _seat_and_legs(rng, mats, w, d, seat_h, frame, cushion)
    back_t = rng.uniform(0.03, 0.05)
    if shape == "dining":
        parts.append(box((-w / 2, 0.0, seat_h), (w / 2, back_t, seat_h + back_h), cushion if rng.random() < 0.5 else frame, rng))
    elif shape == "slat":
        post = 0.035
        for sx in (-1, 1):
            x0 = sx * w / 2 - (post if sx > 0 else 0.0)
            parts.append(box((x0, 0.0, seat_h), (x0 + post, back_t, seat_h + back_h), frame, rng))
        n = int(rng.integers(*SLATS_RANGE))
        for i in range(n):
            z = seat_h + back_h * (0.35 + 0.6 * i / max(n - 1, 1))
            parts.append(box((-w / 2 + post, 0.005, z - 0.03), (w / 2 - post, back_t - 0.005, z), frame, rng))
    else:
        raise ValueError(f"unknown chair shape '{shape}' (shapes: {', '.join(CHAIR_SHAPES)})")
    return normalized("chair", parts)


def _cantilever(rng: np.random.Generator, mats: HouseMaterials, w: float, d: float, seat_h: float,
                back_h: float, cushion: np.ndarray) -> Item:
    """A tube-frame chair without legs: floor runners, front uprights, seat and back."""
    metal, tube = mats.color(rng, "metal"), 0.012
    parts: list[Part] = []
    for sx in (-1, 1):
        x = sx * (w / 2 - tube)
        parts.append(box((x - tube, 0.02, 0.0), (x + tube, d + 0.04, 0.025), metal, rng, bottom=False))
        parts.append(box((x - tube, d + 0.02, 0.025), (x + tube, d + 0.04, seat_h - 0.04), metal, rng))
        parts.append(box((x - tube, 0.0, seat_h), (x + tube, 0.03, seat_h + back_h), metal, rng))
    parts.append(box((-w / 2, 0.0, seat_h - 0.04), (w / 2, d + 0.04, seat_h), cushion, rng))
    parts.append(box((-w / 2 + 0.02, 0.005, seat_h + back_h * 0.4), (w / 2 - 0.02, 0.03, seat_h + back_h), cushion, rng))
    return normalized("chair", parts)


def office_chair(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A swivel chair: five-star base with casters, column, seat, back and often arms."""
    w, d = rng.uniform(0.46, 0.56), rng.uniform(0.46, 0.54)
    seat_h = rng.uniform(0.44, 0.52)
    metal, fabric = mats.color(rng, "metal"), mats.color(rng, "fabric")
    reach = max(w, d) / 2.0 + 0.03
    cy = d / 2.0
    parts = [cylinder((0.0, cy), 0.06, seat_h - 0.07, (0.03, 0.03), None, metal, 8, rng, bottom=False, top=False)]
    turn = rng.uniform(0.0, 2 * math.pi)
    for k in range(STAR_SPOKES):
        a = turn + 2 * math.pi * k / STAR_SPOKES
        tip = (reach * math.cos(a), cy + reach * math.sin(a))
        parts.append(bar((0.0, cy), tip, 0.02, 0.04, 0.08, metal, rng))
        parts.append(cylinder(tip, 0.0, 0.04, (0.025, 0.025), None, metal, 6, rng, bottom=False))
    parts.append(box((-w / 2, 0.0, seat_h - 0.07), (w / 2, d, seat_h), fabric, rng))
    back_top = seat_h + rng.uniform(0.4, 0.6)
    parts.append(box((-w / 2 + 0.03, 0.0, seat_h + 0.05), (w / 2 - 0.03, 0.06, back_top), fabric, rng))
    parts.append(box((-0.03, 0.0, seat_h), (0.03, 0.04, seat_h + 0.05), metal, rng))
    if rng.random() < 0.6:
        for sx in (-1, 1):
            x = sx * (w / 2 - 0.02)
            parts.append(box((x - 0.02, d * 0.3, seat_h), (x + 0.02, d * 0.4, seat_h + 0.2), metal, rng))
            parts.append(box((x - 0.03, d * 0.2, seat_h + 0.2), (x + 0.03, d * 0.8, seat_h + 0.23), metal, rng))
    return normalized("chair", parts)


def couch(rng: np.random.Generator, mats: HouseMaterials, width: float | None = None, category: str = "couch",
          shape: str | None = None) -> Item:
    """A couch of one of :data:`COUCH_SHAPES` (or, narrow, an armchair labelled chair)."""
    shape = shape or COUCH_SHAPES[int(rng.integers(len(COUCH_SHAPES)))]
    if shape not in COUCH_SHAPES:
        raise ValueError(f"unknown couch shape '{shape}' (shapes: {', '.join(COUCH_SHAPES)})")
    w = rng.uniform(1.6, 2.4) if width is None else width
    if shape == "sectional" and width is None:
        w = rng.uniform(2.0, 2.8)
    d = rng.uniform(0.8, 0.98) if category == "couch" else rng.uniform(0.72, 0.88)
    seat_h, back_top = rng.uniform(0.40, 0.46), rng.uniform(0.75, 0.92)
    arm_w, arm_h = rng.uniform(0.1, 0.2), rng.uniform(0.55, 0.66)
    if shape == "armless":
        arm_w, back_top = 0.0, rng.uniform(0.7, 0.82)
    back_t, cushion_t = rng.uniform(0.15, 0.25), rng.uniform(0.1, 0.14)
    fabric = mats.color(rng, "fabric")
    feet_h = 0.08 if rng.random() < 0.6 or shape == "armless" else 0.0
    base_top = seat_h - cushion_t
    parts = []
    if feet_h > 0:
        parts += legs(rng, w, d, feet_h, 0.05, mats.color(rng, "wood" if rng.random() < 0.6 else "metal"))
    parts.append(box((-w / 2, 0.0, feet_h), (w / 2, d, base_top), fabric, rng, bottom=feet_h > 0))
    parts.append(box((-w / 2 + arm_w, 0.0, base_top), (w / 2 - arm_w, back_t, back_top), fabric, rng))
    for sx in (-1, 1) if arm_w > 0 else ():
        x_in, x_out = sx * (w / 2 - arm_w), sx * w / 2
        parts.append(box((min(x_in, x_out), 0.0, base_top), (max(x_in, x_out), d, arm_h), fabric, rng))
    inner = w - 2 * arm_w
    n_cush = 1 if inner < 0.9 else (2 if inner < 1.6 else 3)
    cw = inner / n_cush
    tone = np.clip(fabric * rng.uniform(0.92, 1.08), 0, 255)
    for i in range(n_cush):
        x0 = -inner / 2 + i * cw
        parts.append(box((x0 + 0.005, back_t, base_top), (x0 + cw - 0.005, d, seat_h), tone, rng))
    if shape == "sectional":  # a chaise along one end, reaching forward
        sx = 1 if rng.random() < 0.5 else -1
        cw = rng.uniform(0.7, 0.9)
        x0, x1 = sorted((sx * (w / 2 - arm_w), sx * (w / 2 - arm_w - cw)))
        reach = d + rng.uniform(0.55, 0.8)
        parts.append(box((x0, d, feet_h), (x1, reach, base_top), fabric, rng, bottom=feet_h > 0))
        parts.append(box((x0 + 0.005, d, base_top), (x1 - 0.005, reach, seat_h), tone, rng))
        if arm_w > 0:
            xo0, xo1 = sorted((sx * (w / 2 - arm_w), sx * w / 2))
            parts.append(box((xo0, d, base_top), (xo1, reach, arm_h), fabric, rng))
    return normalized(category, parts)


def stool(rng: np.random.Generator, mats: HouseMaterials, tall: bool | None = None) -> Item:
    """A stool (no back): round or square seat on three or four legs; bar height when tall."""
    tall = rng.random() < 0.35 if tall is None else tall
    h = rng.uniform(0.62, 0.78) if tall else rng.uniform(0.42, 0.5)
    r = rng.uniform(0.16, 0.21)
    frame = mats.color(rng, "wood" if rng.random() < 0.6 else "metal")
    seat = mats.color(rng, "fabric") if rng.random() < 0.4 else frame
    parts: list[Part] = []
    if rng.random() < 0.5:
        parts.append(cylinder((0.0, r), h - 0.04, h, (r, r), None, seat, SEGMENTS, rng))
        n = 3 if rng.random() < 0.5 else 4
        for k in range(n):
            a = 2 * math.pi * k / n + 0.3
            foot = (0.9 * r * math.cos(a), r + 0.9 * r * math.sin(a))
            parts.append(cylinder(foot, 0.0, h - 0.04, (0.018, 0.018), None, frame, 6, rng, bottom=False, top=False))
    else:
        parts += legs(rng, 2 * r, 2 * r, h - 0.04, 0.035, frame)
        parts.append(box((-r, 0.0, h - 0.04), (r, 2 * r, h), seat, rng))
    if tall:
        parts.append(box((-r * 0.8, r * 0.1, h * 0.35), (r * 0.8, r * 0.3, h * 0.35 + 0.025), frame, rng))
    return normalized("stool", parts)


def bench(rng: np.random.Generator, mats: HouseMaterials, width: float | None = None) -> Item:
    """A bench: a long seat on legs or two side panels, sometimes upholstered."""
    w = rng.uniform(0.9, 1.5) if width is None else width
    d, h = rng.uniform(0.32, 0.45), rng.uniform(0.42, 0.48)
    wood = mats.color(rng, "wood")
    top = mats.color(rng, "fabric") if rng.random() < 0.35 else wood
    parts: list[Part] = [box((-w / 2, 0.0, h - 0.05), (w / 2, d, h), top, rng)]
    if rng.random() < 0.5:
        parts += legs(rng, w, d, h - 0.05, 0.045, wood)
    else:
        for sx in (-1, 1):
            x0 = sx * w / 2 - (0.04 if sx > 0 else 0.0) - sx * 0.04
            parts.append(box((x0, 0.0, 0.0), (x0 + 0.04, d, h - 0.05), wood, rng, bottom=False))
        parts.append(box((-w / 2 + 0.1, 0.02, 0.12), (w / 2 - 0.1, d - 0.02, 0.14), wood, rng))
    return normalized("bench", parts)


def ottoman(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A footstool: a padded block or a round pouf, in a couch's fabric."""
    fabric = mats.color(rng, "fabric")
    h = rng.uniform(0.35, 0.45)
    if rng.random() < 0.5:
        r = rng.uniform(0.22, 0.3)
        return normalized("ottoman", [cylinder((0.0, r), 0.0, h, (r, r), (r * 0.95, r * 0.95), fabric, SEGMENTS, rng,
                                               bottom=False)])
    w, d = rng.uniform(0.5, 0.9), rng.uniform(0.45, 0.6)
    parts = legs(rng, w, d, 0.06, 0.04, mats.color(rng, "wood"))
    parts.append(box((-w / 2, 0.0, 0.06), (w / 2, d, h), fabric, rng))
    return normalized("ottoman", parts)
