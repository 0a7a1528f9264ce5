"""Furnishing rooms with per-room-type priors (a bed in a bedroom, a toilet in a bathroom ...).

:data:`ROOM_PRIORS` lists, per room type and in placement order, the recipes to try
and their probabilities (:mod:`objnav.sim.recipes`). Then come the small things real rooms
are full of (SPEC 2.1, "Clutter"), at densities of real homes: pictures along the walls,
things on every table, counter and cabinet top, and things on the floor by the walls.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from objnav.sim.plan_geometry import PLAN_EPS_M, FloorPlan, Rect
from objnav.sim.materials import HouseMaterials
from objnav.sim.placement import Placed, RoomLayout
from objnav.sim.recipes import RECIPES, HouseShapes, RoomContext, on_floor, on_surface, picture

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

DOOR_ZONE_SIDE_MARGIN_M = 0.1  # door zones reach this far past the frame along the wall
ROOM_PRIORS: dict[str, tuple[tuple[str, float], ...]] = {
    "bedroom": (
        ("bed", 1.0),
        ("wardrobe", 0.55),
        ("desk set", 0.25),
        ("tv", 0.2),
        ("dresser", 0.35),
        ("chair", 0.3),
        ("shelf", 0.25),
        ("floor lamp", 0.3),
        ("plant", 0.35),
        ("rug", 0.4),
    ),
    "bathroom": (("toilet", 1.0), ("vanity", 0.95), ("bathtub", 0.6), ("cabinet", 0.2), ("plant", 0.15),
                 ("rug", 0.3)),
    "kitchen": (
        ("kitchen run", 1.0),
        ("kitchen table", 0.45),
        ("stools", 0.35),
        ("chair", 0.2),
        ("cabinet", 0.2),
        ("shelf", 0.15),
        ("plant", 0.3),
    ),
    "living room": (
        ("couch", 1.0),
        ("tv", 0.95),
        ("armchair", 0.5),
        ("couch", 0.2),
        ("shelf", 0.45),
        ("cabinet", 0.35),
        ("floor lamp", 0.5),
        ("stools", 0.15),
        ("plant", 0.65),
        ("plant", 0.3),
        ("rug", 0.55),
    ),
    "dining room": (("dining set", 1.0), ("cabinet", 0.5), ("shelf", 0.3), ("stools", 0.2), ("plant", 0.5),
                    ("rug", 0.2)),
    "office": (
        ("desk set", 1.0),
        ("shelf", 0.7),
        ("cabinet", 0.4),
        ("couch", 0.2),
        ("armchair", 0.2),
        ("tv", 0.15),
        ("floor lamp", 0.3),
        ("plant", 0.45),
        ("rug", 0.3),
    ),
    "hallway": (("cabinet", 0.3), ("bench", 0.35), ("shelf", 0.2), ("coffee table", 0.2), ("plant", 0.45),
                ("rug", 0.4), ("chair", 0.1)),
}
# A living room in a house without a kitchen gets a kitchenette.
KITCHENETTE: tuple[tuple[str, float], ...] = (("kitchen run", 1.0),)
CLUTTER: dict[str, tuple[str, ...]] = {"bathroom": ("plant", "cabinet")}
DEFAULT_CLUTTER = ("plant", "cabinet", "shelf", "chair", "coffee table", "speaker")
CLUTTER_AREA_M2 = 12.0  # one more piece of furniture per this much floor
# Small things (SPEC 2.1: real rooms hold 25-60 objects, most of them small).
PICTURE_WALL_M = 2.5  # one try at a picture per this much wall
PICTURE_PROBABILITY = 0.6
SURFACE_THING_M2 = 0.1  # one try at a small thing per this much table, counter and cabinet top
MAX_SURFACE_TRIES = 30
FLOOR_THING_M2 = 1.6  # one try at a floor thing (a bin, a bag, a box) per this much floor
ON_SURFACE_KINDS: dict[str, dict[str, float]] = {
    "bedroom": {"lamp": 2.0, "books": 2.0, "box": 1.0, "toy": 1.0, "laptop": 0.5, "bottle": 0.5, "vase": 0.5},
    "bathroom": {"bottle": 3.0, "box": 1.0, "vase": 0.3, "bowl": 0.5},
    "kitchen": {"appliance": 3.0, "bottle": 2.0, "bowl": 2.0, "vase": 0.5, "books": 0.3, "box": 0.5},
    "living room": {"books": 2.0, "vase": 1.5, "bowl": 1.0, "lamp": 1.5, "speaker": 0.8, "box": 0.5, "toy": 0.5,
                    "laptop": 0.3},
    "dining room": {"bowl": 2.0, "vase": 2.0, "bottle": 1.0, "books": 0.3, "lamp": 0.5},
    "office": {"monitor": 1.0, "laptop": 1.0, "books": 2.0, "lamp": 1.0, "box": 1.0, "bottle": 0.5},
    "hallway": {"box": 1.0, "bowl": 0.5, "vase": 1.0, "lamp": 0.5, "books": 0.5},
}
ON_FLOOR_KINDS: dict[str, dict[str, float]] = {
    "bedroom": {"laundry": 2.0, "bag": 1.5, "box": 1.5, "toy": 1.0, "bin": 0.7, "books": 0.5, "lamp": 0.3},
    "bathroom": {"bin": 1.0, "laundry": 1.5},
    "kitchen": {"bin": 2.0, "bag": 1.0, "box": 0.5},
    "living room": {"toy": 1.0, "box": 1.0, "lamp": 0.5, "bag": 0.5, "books": 0.5, "bin": 0.3},
    "dining room": {"box": 0.3, "bag": 0.5, "bin": 0.3},
    "office": {"bin": 1.5, "box": 2.0, "bag": 1.0, "lamp": 0.5, "books": 1.0},
    "hallway": {"bag": 2.0, "box": 1.0, "bin": 0.5},
}


def room_layout(room_id: int, rect: Rect, plan: FloorPlan, cfg: HouseConfig) -> RoomLayout:
    """The room's interior (inside the wall faces), its door zones and doorway points."""
    half = cfg.wall_thickness_m / 2
    interior = Rect(rect.x0 + half, rect.y0 + half, rect.x1 - half, rect.y1 - half)
    zones, points = [], []
    for door in plan.doors:
        along = door.width / 2 + cfg.door_frame_width_m + DOOR_ZONE_SIDE_MARGIN_M
        c = cfg.door_clearance_m
        cx, cy = door.center
        if door.axis == "x":
            zones.append(np.array([cx - along, cy - c, 0.0, cx + along, cy + c, 0.0]))
        else:
            zones.append(np.array([cx - c, cy - along, 0.0, cx + c, cy + along, 0.0]))
        if room_id in door.rooms:
            inside = min(c / 2, (interior.depth if door.axis == "x" else interior.width) / 2)
            if door.axis == "x":
                sign = 1.0 if abs(cy - rect.y0) < PLAN_EPS_M else -1.0
                points.append((cx, cy + sign * inside))
            else:
                sign = 1.0 if abs(cx - rect.x0) < PLAN_EPS_M else -1.0
                points.append((cx + sign * inside, cy))
    return RoomLayout(room_id, interior, zones, points)


def _small_things(ctx: RoomContext, room_type: str, rect: Rect) -> None:
    """Pictures (a mirror in bathrooms), things on surfaces and things on the floor."""
    rng = ctx.rng
    if room_type == "bathroom":
        picture(ctx, mirror=True)
    for _ in range(int(2 * (rect.width + rect.depth) / PICTURE_WALL_M)):
        if rng.random() < PICTURE_PROBABILITY:
            picture(ctx)
    tops = sum((s[3] - s[0]) * (s[4] - s[1]) for p in ctx.layout.placed for s in p.surfaces)
    for _ in range(min(MAX_SURFACE_TRIES, int(tops / SURFACE_THING_M2))):
        on_surface(ctx, ON_SURFACE_KINDS[room_type])
    for _ in range(int(rect.area / FLOOR_THING_M2)):
        on_floor(ctx, ON_FLOOR_KINDS[room_type])


def furnish(rng: np.random.Generator, plan: FloorPlan, mats: HouseMaterials, cfg: HouseConfig,
            shapes: HouseShapes) -> list[Placed]:
    """Furnish every room in id order; returns all placed items."""
    placed: list[Placed] = []
    has_kitchen = "kitchen" in plan.room_types
    for room_id, (room_type, rect) in enumerate(zip(plan.room_types, plan.rects)):
        ctx = RoomContext(rng, mats, room_layout(room_id, rect, plan, cfg), shapes)
        priors = list(ROOM_PRIORS[room_type])
        if room_type == "living room" and not has_kitchen:
            priors[1:1] = KITCHENETTE
        n_clutter = int(rng.integers(cfg.clutter_per_room_range[0], cfg.clutter_per_room_range[1] + 1))
        n_clutter += int(rect.area // CLUTTER_AREA_M2)
        clutter = CLUTTER.get(room_type, DEFAULT_CLUTTER)
        priors += [(clutter[int(rng.integers(len(clutter)))], 1.0) for _ in range(n_clutter)]
        for recipe, probability in priors:
            if rng.random() < probability:
                RECIPES[recipe](ctx)
        _small_things(ctx, room_type, rect)
        placed.extend(ctx.layout.placed)
    return placed
