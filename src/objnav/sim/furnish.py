"""Furnishing rooms with per-room-type priors (a bed in a bedroom, a toilet in a bathroom ...).

:data:`ROOM_PRIORS` lists, per room type and in placement order, the recipes to try
and their probabilities; a recipe builds an object or a group (a bed with nightstands,
a dining table with chairs, a kitchen run) and asks the room's
:class:`~objnav.sim.placement.RoomLayout` for a pose. Recipes that cannot find a pose
fall back to smaller variants, then give up, so a small room simply holds less.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from objnav.sim import furniture as fu
from objnav.sim import objects as ob
from objnav.sim.floorplan import FloorPlan, Rect
from objnav.sim.materials import HouseMaterials
from objnav.sim.placement import SIDES, Group, Member, Placed, RoomLayout

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

OPPOSITE = {"S": "N", "N": "S", "E": "W", "W": "E"}
WALL_TV_PROBABILITY = 0.4
NIGHTSTAND_GAP_M = 0.05
CHAIR_GAP_M = 0.05  # between a chair and its table or desk
DOOR_ZONE_SIDE_MARGIN_M = 0.1
RUN_DEPTH_M = 0.8  # a kitchen run's footprint depth (deepest fridge + handles)
RUN_LENGTH_RANGE_M = (2.0, 4.2)
MIN_RUN_M = 1.25  # sink + stove  # door zones reach this far past the frame along the wall
ROOM_PRIORS: dict[str, tuple[tuple[str, float], ...]] = {
    "bedroom": (
        ("bed", 1.0),
        ("wardrobe", 0.55),
        ("desk set", 0.25),
        ("tv", 0.2),
        ("dresser", 0.35),
        ("chair", 0.3),
        ("shelf", 0.25),
        ("plant", 0.35),
        ("rug", 0.4),
    ),
    "bathroom": (("toilet", 1.0), ("vanity", 0.95), ("bathtub", 0.6), ("cabinet", 0.2), ("plant", 0.15), ("rug", 0.3)),
    "kitchen": (
        ("kitchen run", 1.0),
        ("kitchen table", 0.45),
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
        ("plant", 0.65),
        ("plant", 0.3),
        ("rug", 0.55),
    ),
    "dining room": (("dining set", 1.0), ("cabinet", 0.5), ("shelf", 0.3), ("plant", 0.5), ("rug", 0.2)),
    "office": (
        ("desk set", 1.0),
        ("shelf", 0.7),
        ("cabinet", 0.4),
        ("couch", 0.2),
        ("armchair", 0.2),
        ("tv", 0.15),
        ("plant", 0.45),
        ("rug", 0.3),
    ),
    "hallway": (("cabinet", 0.3), ("shelf", 0.2), ("plant", 0.45), ("rug", 0.4), ("chair", 0.1)),
}
# A living room in a house without a kitchen gets a kitchenette.
KITCHENETTE: tuple[tuple[str, float], ...] = (("kitchen run", 1.0),)
CLUTTER: dict[str, tuple[str, ...]] = {"bathroom": ("plant", "cabinet")}
DEFAULT_CLUTTER = ("plant", "cabinet", "shelf", "chair")
CLUTTER_AREA_M2 = 12.0  # one more clutter item per this much floor


@dataclass
class RoomContext:
    rng: np.random.Generator
    mats: HouseMaterials
    layout: RoomLayout
    state: dict[str, str] = field(default_factory=dict)


def _bed(ctx: RoomContext) -> bool:
    rng, mats = ctx.rng, ctx.mats
    for double in (None, False):
        b = ob.bed(rng, mats, double=double)
        bw = b.aabb()[3] - b.aabb()[0]
        members = [Member(b)]
        n_stands = int(rng.choice(3, p=[0.2, 0.3, 0.5]))
        stand_sides = [-1, 1] if n_stands == 2 else [int(rng.choice([-1, 1]))] * n_stands
        for sx in stand_sides:
            ns = fu.nightstand(rng, mats)
            nw = ns.aabb()[3] - ns.aabb()[0]
            members.append(Member(ns, 0, (sx * (bw / 2 + NIGHTSTAND_GAP_M + nw / 2), 0.0, 0.0)))
        for group in (Group(members), Group(members[:1])):
            if ctx.layout.place(rng, group, "wall", attempts=60):
                return True
    return False


def _tv(ctx: RoomContext) -> bool:
    """A tv facing the couch if there is one: on the wall, or on a stand on a low cabinet."""
    rng = ctx.rng
    tries: list[tuple[str, ...]] = [SIDES]
    if "couch" in ctx.state:
        tries.insert(0, (OPPOSITE[ctx.state["couch"]],))
    on_wall = rng.random() < WALL_TV_PROBABILITY
    for sides in tries:
        for wall in (on_wall, not on_wall):
            if wall:
                group = Group.of(ob.tv_on_wall(rng))
            else:
                cab = fu.cabinet(rng, ctx.mats, "tv" if rng.random() < 0.7 else "low")
                cbb = cab.aabb()
                tv = ob.tv_on_stand(rng, max_width=cbb[3] - cbb[0] - 0.1)
                depth = tv.aabb()[4]
                group = Group([Member(cab), Member(tv, 0, (0.0, (cbb[4] - depth) / 2, float(cab.support_height)))])
            if ctx.layout.place(rng, group, "wall", attempts=25, sides=sides):
                return True
    return False


def _couch(ctx: RoomContext, category: str = "couch") -> bool:
    for width in (None, 1.45):
        item = ob.couch(ctx.rng, ctx.mats, width=width) if category == "couch" else ob.armchair(ctx.rng, ctx.mats)
        placed = ctx.layout.place(ctx.rng, Group.of(item, spacing=0.1), "wall", attempts=50)
        if placed:
            ctx.state.setdefault(category, ctx.layout.side_of(placed[0]))
            return True
    return False


def _chairs_around(table: ob.Item, chair: ob.Item, per_side: int, ends: bool) -> list[Member]:
    """A table with ``per_side`` chairs on both long sides (and one at each end), facing it."""
    tbb, cbb = table.aabb(), chair.aabb()
    tw, td, cd = tbb[3] - tbb[0], tbb[4] - tbb[1], cbb[4] - cbb[1]
    members = [Member(table, 0, (0.0, cd + CHAIR_GAP_M, 0.0))]
    for i in range(per_side):
        x = (i + 0.5) * tw / per_side - tw / 2
        members.append(Member(chair, 0, (x, 0.0, 0.0)))
        members.append(Member(chair, 2, (x, 2 * cd + 2 * CHAIR_GAP_M + td, 0.0)))
    if ends:
        y = cd + CHAIR_GAP_M + td / 2
        members.append(Member(chair, 3, (-tw / 2 - CHAIR_GAP_M - cd, y, 0.0)))
        members.append(Member(chair, 1, (tw / 2 + CHAIR_GAP_M + cd, y, 0.0)))
    return members


def _dining(ctx: RoomContext, small: bool) -> bool:
    rng, mats = ctx.rng, ctx.mats
    for shrink in (1.0, 0.8, 0.65):
        w = rng.uniform(0.8, 1.2) if small else rng.uniform(1.2, 2.0) * shrink
        d = rng.uniform(0.7, 0.9) if small else rng.uniform(0.8, 1.0)
        table = fu.dining_table(rng, mats, w, d)
        chair = ob.chair(rng, mats)
        tw = table.aabb()[3] - table.aabb()[0]
        per_side = int(np.clip((tw + 0.1) // 0.62, 1, 3))
        for n_side, ends in ((per_side, tw > 1.3 and rng.random() < 0.5), (per_side, False), (1, False)):
            group = Group(_chairs_around(table, chair, n_side, ends), spacing=0.1)
            if ctx.layout.place(rng, group, "free", attempts=25, margin=0.3):
                return True
    return False


def _desk_set(ctx: RoomContext) -> bool:
    rng, mats = ctx.rng, ctx.mats
    for _ in range(2):
        desk = fu.desk(rng, mats)
        chair = ob.office_chair(rng, mats) if rng.random() < 0.5 else ob.chair(rng, mats)
        dd, cd = desk.aabb()[4], chair.aabb()[4]
        group = Group([Member(desk), Member(chair, 2, (rng.uniform(-0.15, 0.15), dd + CHAIR_GAP_M + cd, 0.0))])
        if ctx.layout.place(rng, group, "wall", attempts=40):
            return True
    return False


def _kitchen_run(ctx: RoomContext) -> bool:
    """Fridge, counters, sink and stove side by side along one wall."""
    rng, mats = ctx.rng, ctx.mats
    spans = {s: ctx.layout.free_wall_span(s, RUN_DEPTH_M) for s in SIDES}
    jitter = rng.random(4)
    for side in sorted(SIDES, key=lambda s: -(spans[s][1] - spans[s][0]) - 0.3 * jitter[SIDES.index(s)]):
        span = spans[side][1] - spans[side][0]
        if span < MIN_RUN_M:
            continue
        length = min(span - 0.05, rng.uniform(*RUN_LENGTH_RANGE_M))
        height = rng.uniform(*fu.COUNTER_HEIGHT_RANGE_M)
        top, front = mats.color(rng, "stone"), mats.color(rng, "wood")
        core = [fu.kitchen_sink(rng, mats, rng.uniform(0.6, 0.9), height, top, front), fu.stove(rng, mats, height)]
        core = [core[int(i)] for i in rng.permutation(2)]
        fixed = sum(it.aabb()[3] - it.aabb()[0] for it in core)
        fridge = fu.refrigerator(rng, mats) if rng.random() < 0.85 else None
        if fridge is not None and length - fixed - (fridge.aabb()[3] - fridge.aabb()[0]) >= 0.3:
            fixed += fridge.aabb()[3] - fridge.aabb()[0]
        else:
            fridge = None
        rest = length - fixed
        if rest < 0:
            continue
        n_counters = 3 if rest > 1.2 else (2 if rest > 0.6 else (1 if rest > 0.3 else 0))
        widths = rng.dirichlet(np.ones(n_counters)) * rest if n_counters else []
        counters = [fu.counter(rng, mats, float(w), height, top, front) for w in widths if w >= 0.2]
        seq = (
            ([fridge] if fridge is not None else [])
            + counters[:1]
            + [core[0]]
            + counters[1:2]
            + [core[1]]
            + counters[2:]
        )
        if rng.random() < 0.5:
            seq = seq[::-1]
        members, x = [], 0.0
        for it in seq:
            w = it.aabb()[3] - it.aabb()[0]
            members.append(Member(it, 0, (x + w / 2, 0.0, 0.0)))
            x += w
        if ctx.layout.place(rng, Group(members), "wall", attempts=20, sides=(side,), window=spans[side]):
            return True
    return False


def _bathtub(ctx: RoomContext) -> bool:
    r = ctx.layout.interior
    for _ in range(2):
        longest = max(r.width, r.depth) - 0.02
        if longest < 1.4:
            return False
        tub = fu.bathtub(ctx.rng, ctx.mats, length=min(ctx.rng.uniform(1.5, 1.8), longest))
        if ctx.layout.place(ctx.rng, Group.of(tub), "corner", attempts=20):
            return True
    return False


def _plant(ctx: RoomContext) -> bool:
    mode = "corner" if ctx.rng.random() < 0.6 else "wall"
    return bool(ctx.layout.place(ctx.rng, Group.of(ob.potted_plant(ctx.rng, ctx.mats)), mode, attempts=30))


def _rug(ctx: RoomContext) -> bool:
    r = ctx.layout.interior
    if min(r.width, r.depth) - 0.8 < fu.RUG_MIN_SIDE_M:
        return False
    item = fu.rug(ctx.rng, ctx.mats, max_w=max(r.width, r.depth) - 0.8, max_d=min(r.width, r.depth) - 0.8)
    return bool(ctx.layout.place(ctx.rng, Group.of(item, spacing=0.1), "free", attempts=20, margin=0.3))


def _wall_item(
    build: Callable[[RoomContext], ob.Item], spacing: float = 0.05, attempts: int = 30
) -> Callable[[RoomContext], bool]:
    def recipe(ctx: RoomContext) -> bool:
        return bool(ctx.layout.place(ctx.rng, Group.of(build(ctx), spacing), "wall", attempts=attempts))

    return recipe


RECIPES: dict[str, Callable[[RoomContext], bool]] = {
    "bed": _bed,
    "tv": _tv,
    "couch": _couch,
    "armchair": lambda ctx: _couch(ctx, "armchair"),
    "dining set": lambda ctx: _dining(ctx, small=False),
    "kitchen table": lambda ctx: _dining(ctx, small=True),
    "desk set": _desk_set,
    "kitchen run": _kitchen_run,
    "bathtub": _bathtub,
    "plant": _plant,
    "rug": _rug,
    "toilet": _wall_item(lambda c: ob.toilet(c.rng, c.mats), spacing=0.12, attempts=80),
    "vanity": _wall_item(lambda c: fu.bathroom_sink(c.rng, c.mats), attempts=40),
    "wardrobe": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "tall")),
    "dresser": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "low")),
    "cabinet": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "low")),
    "shelf": _wall_item(lambda c: fu.shelf(c.rng, c.mats)),
    "chair": _wall_item(lambda c: ob.chair(c.rng, c.mats)),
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
                sign = 1.0 if abs(cy - rect.y0) < 1e-6 else -1.0
                points.append((cx, cy + sign * inside))
            else:
                sign = 1.0 if abs(cx - rect.x0) < 1e-6 else -1.0
                points.append((cx + sign * inside, cy))
    return RoomLayout(room_id, interior, zones, points)


def furnish(rng: np.random.Generator, plan: FloorPlan, mats: HouseMaterials, cfg: HouseConfig) -> list[Placed]:
    """Furnish every room in id order; returns all placed items."""
    placed: list[Placed] = []
    has_kitchen = "kitchen" in plan.room_types
    for room_id, (room_type, rect) in enumerate(zip(plan.room_types, plan.rects)):
        ctx = RoomContext(rng, mats, room_layout(room_id, rect, plan, cfg))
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
        placed.extend(ctx.layout.placed)
    return placed
