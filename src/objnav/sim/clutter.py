"""Small non-goal things: lamps, boxes, books, toys, bins, laundry, bags, appliances ...

Real rooms hold tens of objects, most of them small and not what the robot looks for
(MP3D about 25 per room, HM3D-Semantics about 60; SPEC 2.1). These builders make them as
composed low-poly meshes, in the frame of :mod:`objnav.sim.objects` (footprint centred on
x = 0, back at y = 0, standing on z = 0). Some look like goals on purpose, as their real
counterparts do to a detector: a monitor or a dark picture like a tv, a vase of flowers
like a potted plant.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from objnav.sim.materials import SCREEN_RGB, TV_BEZEL_RGB, HouseMaterials
from objnav.sim.furniture import INSCRIBED
from objnav.sim.objects import SEGMENTS, TOP_HEADROOM_M, Item, legs, normalized
from objnav.sim.shapes import Part, blob, box, cylinder
from objnav.sim.textures import tinted

Builder = Callable[[np.random.Generator, HouseMaterials], Item]
CARDBOARD_RGB = (176, 140, 98)
PICTURE_CENTER_RANGE_M = (1.25, 1.7)
MONITOR_WIDTH_RANGE_M = (0.48, 0.7)
DARK_PICTURE_PROBABILITY = 0.15  # black-framed dark prints look like a screen


def _any_color(rng: np.random.Generator, kind: str = "plain") -> np.ndarray:
    return tinted(rng.uniform(30, 230, size=3), kind)


def table_lamp(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    h = rng.uniform(0.3, 0.55)
    metal, shade = mats.color(rng, "metal"), mats.color(rng, "linen")
    r = rng.uniform(0.1, 0.17)
    parts = [cylinder((0.0, r), 0.0, 0.03, (0.07, 0.07), None, metal, 8, rng, bottom=False),
             cylinder((0.0, r), 0.03, h * 0.65, (0.012, 0.012), None, metal, 6, rng, bottom=False, top=False),
             cylinder((0.0, r), h * 0.6, h, (r, r), (r * 0.65, r * 0.65), shade, SEGMENTS, rng)]
    return normalized("lamp", parts)


def floor_lamp(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    h = rng.uniform(1.35, 1.75)
    metal, shade = mats.color(rng, "metal"), mats.color(rng, "linen")
    r = rng.uniform(0.16, 0.24)
    parts = [cylinder((0.0, r), 0.0, 0.03, (0.14, 0.14), None, metal, SEGMENTS, rng, bottom=False),
             cylinder((0.0, r), 0.03, h - 0.2, (0.015, 0.015), None, metal, 6, rng, bottom=False, top=False),
             cylinder((0.0, r), h - 0.3, h, (r, r), (r * 0.6, r * 0.6), shade, SEGMENTS, rng)]
    return normalized("lamp", parts)


def cardboard_box(rng: np.random.Generator, mats: HouseMaterials, small: bool = False) -> Item:
    """One to three stacked boxes (cardboard or plastic storage), with a tape strip."""
    parts: list[Part] = []
    z = 0.0
    for _ in range(1 if small else int(rng.integers(1, 4))):
        w = rng.uniform(0.2, 0.35) if small else rng.uniform(0.3, 0.6)
        d, h = w * rng.uniform(0.6, 1.0), rng.uniform(0.15, 0.4)
        color = tinted(np.clip(np.asarray(CARDBOARD_RGB) + rng.normal(0, 10, 3), 0, 255), "paint") \
            if rng.random() < 0.7 else _any_color(rng)
        parts.append(box((-w / 2, 0.0, z), (w / 2, d, z + h), color, rng, bottom=z > 0))
        parts.append(box((-0.025, 0.0, z + h), (0.025, d, z + h + 0.003), (200, 180, 140), rng))
        z += h + 0.003
    return normalized("box", parts)


def books(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A stack of books lying flat."""
    parts: list[Part] = []
    z = 0.0
    for _ in range(int(rng.integers(2, 7))):
        w, d, t = rng.uniform(0.15, 0.3), rng.uniform(0.2, 0.32), rng.uniform(0.02, 0.05)
        dx, dy = rng.uniform(-0.02, 0.02, size=2)
        parts.append(box((-w / 2 + dx, dy + 0.03, z), (w / 2 + dx, d + dy + 0.03, z + t), _any_color(rng), rng,
                         bottom=z > 0))
        z += t
    return normalized("books", parts)


def toy(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A ball, a toy truck, a teddy bear or a few building blocks, in bright plastic colours."""
    kind = int(rng.integers(4))
    if kind == 0:
        r = rng.uniform(0.08, 0.14)
        return normalized("toy", [blob((0.0, r, r), (r, r, r), _any_color(rng), rng, roughness=0.03)], ground=True)
    if kind == 1:
        w, d, h = rng.uniform(0.2, 0.35), rng.uniform(0.12, 0.18), rng.uniform(0.08, 0.12)
        body = _any_color(rng)
        parts = [box((-w / 2, 0.0, 0.04), (w / 2, d, 0.04 + h), body, rng),
                 box((-w / 2, 0.01, 0.04 + h), (-w / 2 + w * 0.4, d - 0.01, 0.1 + h), _any_color(rng), rng)]
        for sx in (-1, 1):
            for y in (0.0, d - 0.02):
                parts.append(cylinder((sx * w * 0.32, y + 0.01), 0.0, 0.06, (0.03, 0.03), None, (30, 30, 30), 8,
                                      rng, bottom=False))
        return normalized("toy", parts)
    if kind == 2:
        r = rng.uniform(0.09, 0.14)
        fur = tinted(rng.uniform(110, 200, size=3) * np.array([1.0, 0.8, 0.6]), "fabric")
        return normalized("toy", [blob((0.0, r, r), (r, r * 0.8, r), fur, rng),
                                  blob((0.0, r, 2.3 * r), (r * 0.7, r * 0.65, r * 0.7), fur, rng)], ground=True)
    parts = []
    for _ in range(int(rng.integers(3, 7))):
        s = rng.uniform(0.04, 0.08)
        x, y = rng.uniform(-0.12, 0.12, size=2)
        parts.append(box((x, y + 0.15, 0.0), (x + s, y + 0.15 + s, s), _any_color(rng), rng, bottom=False))
    return normalized("toy", parts)


def waste_bin(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A bin: round or square, open or with a lid."""
    h, r = rng.uniform(0.28, 0.6), rng.uniform(0.12, 0.2)
    color = mats.color(rng, "metal") if rng.random() < 0.5 else _any_color(rng)
    if rng.random() < 0.5:
        parts = [cylinder((0.0, r), 0.0, h, (r * 0.9, r * 0.9), (r, r), color, SEGMENTS, rng, bottom=False,
                          top=rng.random() < 0.5)]
    else:
        parts = [box((-r, 0.0, 0.0), (r, 2 * r, h), color, rng, bottom=False)]
    parts.append(cylinder((0.0, r), h - 0.05, h - 0.04, (r * 0.85, r * 0.85), None, (40, 40, 42), 8, rng,
                          bottom=False))
    return normalized("bin", parts)


def laundry(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A laundry basket with clothes heaped in it, or a pile of clothes on the floor."""
    parts: list[Part] = []
    h, r = 0.0, rng.uniform(0.2, 0.3)
    if rng.random() < 0.65:
        h = rng.uniform(0.3, 0.55)
        basket = tinted(rng.uniform(120, 230, size=3), "fabric")
        parts.append(cylinder((0.0, r), 0.0, h, (r * 0.85, r * 0.7), (r, r * 0.85), basket, SEGMENTS, rng,
                              bottom=False, top=False))
    for _ in range(int(rng.integers(2, 5))):
        c = rng.uniform(-r * 0.4, r * 0.4, size=2)
        parts.append(blob((c[0], r + c[1], h + 0.06), (r * 0.6, r * 0.5, 0.1), mats.color(rng, "fabric"), rng))
    return normalized("laundry", parts, ground=True)


def bag(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A backpack or a shopping bag standing on the floor."""
    w, d, h = rng.uniform(0.28, 0.4), rng.uniform(0.15, 0.25), rng.uniform(0.3, 0.48)
    color = mats.color(rng, "fabric") if rng.random() < 0.6 else tinted(np.asarray(CARDBOARD_RGB) * 1.05, "paint")
    parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h), color, rng, bottom=False),
             box((-w / 2 + 0.04, d, 0.05), (w / 2 - 0.04, d + 0.05, h * 0.55), np.clip(color * 0.85, 0, 255), rng),
             box((-0.08, d * 0.4, h), (0.08, d * 0.6, h + 0.06), np.clip(color * 0.8, 0, 255), rng)]
    return normalized("bag", parts)


def appliance(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A small kitchen appliance: microwave, kettle, toaster or coffee machine."""
    body = mats.color(rng, "appliance")
    kind = int(rng.integers(4))
    if kind == 0:  # microwave
        w, d, h = rng.uniform(0.45, 0.55), rng.uniform(0.32, 0.4), rng.uniform(0.26, 0.32)
        parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h), body, rng, bottom=False),
                 box((-w / 2 + 0.03, d, 0.04), (w / 2 - 0.14, d + 0.005, h - 0.04), SCREEN_RGB, rng)]
    elif kind == 1:  # kettle
        r, h = rng.uniform(0.07, 0.1), rng.uniform(0.2, 0.26)
        parts = [cylinder((0.0, r), 0.0, h, (r, r), (r * 0.8, r * 0.8), body, SEGMENTS, rng, bottom=False),
                 box((-0.015, 2 * r, h * 0.3), (0.015, 2 * r + 0.05, h * 0.9), np.clip(body * 0.6, 0, 255), rng)]
    elif kind == 2:  # toaster
        w, d, h = rng.uniform(0.26, 0.34), rng.uniform(0.15, 0.2), rng.uniform(0.17, 0.21)
        parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h), body, rng, bottom=False),
                 box((-w / 2 + 0.04, d * 0.25, h), (w / 2 - 0.04, d * 0.4, h + 0.004), (30, 30, 30), rng),
                 box((-w / 2 + 0.04, d * 0.6, h), (w / 2 - 0.04, d * 0.75, h + 0.004), (30, 30, 30), rng)]
    else:  # coffee machine
        w, d, h = rng.uniform(0.2, 0.3), rng.uniform(0.3, 0.38), rng.uniform(0.3, 0.4)
        parts = [box((-w / 2, 0.0, 0.0), (w / 2, d * 0.45, h), body, rng, bottom=False),
                 box((-w / 2, 0.0, h * 0.75), (w / 2, d, h), body, rng),
                 box((-w / 2, 0.0, 0.0), (w / 2, d, 0.03), np.clip(body * 0.5, 0, 255), rng, bottom=False)]
    return normalized("appliance", parts)


def monitor(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A computer monitor on a stand: a small tv look-alike on desks."""
    width = rng.uniform(*MONITOR_WIDTH_RANGE_M)
    height = width * rng.uniform(0.56, 0.63)
    y = 0.1
    z0 = rng.uniform(0.08, 0.14)
    parts = [box((-0.1, 0.0, 0.0), (0.1, 0.18, 0.015), TV_BEZEL_RGB, rng),
             box((-0.025, y - 0.02, 0.015), (0.025, y, z0 + 0.05), TV_BEZEL_RGB, rng),
             box((-width / 2, y, z0), (width / 2, y + 0.025, z0 + height), TV_BEZEL_RGB, rng),
             box((-width / 2 + 0.01, y + 0.025, z0 + 0.01), (width / 2 - 0.01, y + 0.028, z0 + height - 0.01),
                 SCREEN_RGB, rng, jitter=1.5)]
    return normalized("monitor", parts)


def speaker(rng: np.random.Generator, mats: HouseMaterials, tall: bool | None = None) -> Item:
    """A loudspeaker: a tall floor cabinet or a bookshelf box, with two cones on the front."""
    tall = rng.random() < 0.5 if tall is None else tall
    w, d = rng.uniform(0.16, 0.26), rng.uniform(0.2, 0.3)
    h = rng.uniform(0.8, 1.1) if tall else rng.uniform(0.25, 0.36)
    body = mats.color(rng, "wood") if rng.random() < 0.4 else tinted(TV_BEZEL_RGB, "plain")
    parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, h), body, rng, bottom=False)]
    for z, r in ((h * 0.8, w * 0.25), (h * 0.5, w * 0.38)):
        ring = cylinder((0.0, 0.0), 0.0, 0.01, (r, r), None, (22, 22, 24), 8, rng, bottom=False)
        ring.vertices[:] = ring.vertices[:, [0, 2, 1]] + np.array([0.0, d, z])  # face +y
        ring.faces[:] = ring.faces[:, ::-1]  # the axis swap mirrors: keep faces outward
        parts.append(ring)
    return normalized("speaker", parts)


def picture(rng: np.random.Generator, mats: HouseMaterials, mirror: bool = False) -> Item:
    """A framed picture (or a mirror) hanging on a wall: z is its real height."""
    w, h = rng.uniform(0.3, 1.1), rng.uniform(0.3, 0.9)
    if mirror:
        w, h = rng.uniform(0.4, 0.8), rng.uniform(0.5, 1.0)
    zc = rng.uniform(*PICTURE_CENTER_RANGE_M)
    frame = mats.color(rng, "wood") if rng.random() < 0.6 else tinted(TV_BEZEL_RGB, "plain")
    f = rng.uniform(0.02, 0.05)
    if mirror:
        art = tinted((196, 206, 212), "plain")
    elif rng.random() < DARK_PICTURE_PROBABILITY:
        art, frame = tinted(rng.uniform(15, 45, size=3), "plain"), tinted(TV_BEZEL_RGB, "plain")
    else:
        art = _any_color(rng, "paint")
    parts = [box((-w / 2, 0.0, zc - h / 2), (w / 2, 0.025, zc + h / 2), frame, rng),
             box((-w / 2 + f, 0.025, zc - h / 2 + f), (w / 2 - f, 0.03, zc + h / 2 - f), art, rng)]
    return normalized("mirror" if mirror else "picture", parts)


def bottle(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    r, h = rng.uniform(0.03, 0.05), rng.uniform(0.15, 0.32)
    color = _any_color(rng)
    return normalized("bottle", [cylinder((0.0, r), 0.0, h * 0.7, (r, r), None, color, 8, rng, bottom=False),
                                 cylinder((0.0, r), h * 0.7, h, (r, r), (r * 0.35, r * 0.35), color, 8, rng)])


def vase(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """A vase, often with flowers or leafy stems: a potted-plant look-alike."""
    r, h = rng.uniform(0.05, 0.1), rng.uniform(0.15, 0.35)
    parts = [cylinder((0.0, r), 0.0, h, (r * 0.8, r * 0.8), (r * 0.6, r * 0.6), mats.color(rng, "pot"), SEGMENTS, rng,
                      bottom=False)]
    if rng.random() < 0.6:
        green = mats.color(rng, "plant")
        for _ in range(int(rng.integers(2, 5))):
            c = rng.uniform(-r, r, size=2)
            bloom = tinted(rng.uniform(60, 240, size=3), "leaf") if rng.random() < 0.5 else green
            parts.append(blob((c[0], r + c[1], h + rng.uniform(0.05, 0.2)), (0.06, 0.06, 0.06), bloom, rng))
    return normalized("vase", parts)


def bowl(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    r, h = rng.uniform(0.08, 0.16), rng.uniform(0.05, 0.1)
    parts = [cylinder((0.0, r), 0.0, h, (r * 0.55, r * 0.55), (r, r), mats.color(rng, "ceramic"), SEGMENTS, rng,
                      bottom=False, top=False)]
    if rng.random() < 0.5:  # fruit
        for _ in range(int(rng.integers(2, 5))):
            c = rng.uniform(-r * 0.4, r * 0.4, size=2)
            parts.append(blob((c[0], r + c[1], h), (0.04, 0.04, 0.04), tinted(rng.uniform(60, 240, size=3), "plain"),
                              rng, roughness=0.05))
    return normalized("bowl", parts)


def laptop(rng: np.random.Generator, mats: HouseMaterials) -> Item:
    """An open laptop: base and a lid tilted back (a step of two thin boxes)."""
    w, d = rng.uniform(0.3, 0.38), rng.uniform(0.21, 0.25)
    shell = mats.color(rng, "metal")
    lid_h = d * 0.9
    parts = [box((-w / 2, 0.0, 0.0), (w / 2, d, 0.018), shell, rng),
             box((-w / 2, 0.0, 0.018), (w / 2, 0.012, 0.018 + lid_h), shell, rng),
             box((-w / 2 + 0.01, 0.012, 0.03), (w / 2 - 0.01, 0.014, 0.01 + lid_h), SCREEN_RGB, rng)]
    return normalized("laptop", parts)


def coffee_table(rng: np.random.Generator, mats: HouseMaterials, side: bool = False) -> Item:
    """A low table: a coffee table before a couch, or a small side table beside it."""
    if side:
        w = d = rng.uniform(0.38, 0.55)
        h = rng.uniform(0.45, 0.6)
    else:
        w, d, h = rng.uniform(0.8, 1.3), rng.uniform(0.45, 0.7), rng.uniform(0.35, 0.46)
    wood = mats.color(rng, "wood")
    if side and rng.random() < 0.5:
        r = w / 2
        parts = [cylinder((0.0, r), h - 0.03, h, (r, r), None, wood, SEGMENTS, rng),
                 cylinder((0.0, r), 0.0, h - 0.03, (0.03, 0.03), None, mats.color(rng, "metal"), 6, rng,
                          bottom=False, top=False),
                 cylinder((0.0, r), 0.0, 0.03, (r * 0.6, r * 0.6), None, mats.color(rng, "metal"), 8, rng,
                          bottom=False)]
        half = r * INSCRIBED
        return normalized("coffee table", parts, support_height=h,
                          surfaces=[np.array([-half, r - half, h, half, r + half, h + TOP_HEADROOM_M])])
    else:
        parts = [box((-w / 2, 0.0, h - 0.04), (w / 2, d, h), wood, rng)]
        parts += legs(rng, w, d, h - 0.04, 0.045, wood if rng.random() < 0.6 else mats.color(rng, "metal"))
        if not side and rng.random() < 0.5:
            parts.append(box((-w / 2 + 0.05, 0.05, 0.1), (w / 2 - 0.05, d - 0.05, 0.12), wood, rng))
    return normalized("coffee table", parts, support_height=h)


# What may stand on tables, counters, desks and cabinet tops, and what stands on floors.
ON_SURFACES: dict[str, Builder] = {
    "lamp": table_lamp, "books": books, "box": lambda r, m: cardboard_box(r, m, small=True), "bottle": bottle,
    "vase": vase, "bowl": bowl, "laptop": laptop, "appliance": appliance, "toy": toy, "speaker":
        lambda r, m: speaker(r, m, tall=False), "monitor": monitor,
}
ON_FLOORS: dict[str, Builder] = {
    "box": cardboard_box, "bin": waste_bin, "laundry": laundry, "bag": bag, "toy": toy, "lamp": floor_lamp,
    "books": books,
}
