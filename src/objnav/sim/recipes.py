"""Recipes: how one piece of furniture, or a group, goes into a room.

A recipe builds an object or a group (a bed with nightstands, a dining table with chairs, a
kitchen run, a toilet with a bin beside it) and asks the room's
:class:`~objnav.sim.placement.RoomLayout` for a pose; it falls back to smaller variants, then
gives up, so a small room simply holds less. Goal objects take the shapes the house chose
(:class:`HouseShapes`), and look-alikes stand where they do in homes: stools and benches by
chairs and couches, a cabinet and speakers by the tv, a bin by the toilet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from objnav.sim import clutter as cl
from objnav.sim import furniture as fu
from objnav.sim import objects as ob
from objnav.sim import seating as se
from objnav.sim.materials import HouseMaterials
from objnav.sim.placement import GROUP_SPACING_M, SIDES, Group, Member, RoomLayout

OPPOSITE = {"S": "N", "N": "S", "E": "W", "W": "E"}
NIGHTSTAND_GAP_M = 0.05
CHAIR_GAP_M = 0.05  # between a chair and its table or desk
RUN_DEPTH_M = 0.8  # a kitchen run's footprint depth (deepest fridge + handles)
RUN_LENGTH_RANGE_M = (2.0, 4.2)
MIN_RUN_M = 1.25  # sink + stove
WALL_TV_PROBABILITY = 0.4
BESIDE_GAP_M = 0.08  # a bin beside a toilet, a side table beside a couch arm
FRONT_GAP_RANGE_M = (0.35, 0.5)  # legroom between a couch and its coffee table or footstool
BED_FOOT_GAP_M = 0.1
DINING_CHAIR_SHAPES = ("dining", "slat", "cantilever")
BUNK_PROBABILITY = 0.25  # a single bed is a bunk bed
OFFICE_CHAIR_PROBABILITY = 0.7  # a house's desk chair is an office chair, not a dining-style one
SINGLE_BED_PROBABILITY = 0.3  # a bed is a single; the rest are doubles where they fit
NIGHTSTAND_COUNT_WEIGHTS = (0.2, 0.3, 0.5)  # a bed has 0, 1 or 2 nightstands: most have a pair
BED_BENCH_PROBABILITY = 0.3  # a bench at a bed's foot
STAND_TV_MEDIA_UNIT_PROBABILITY = 0.7  # a tv on a stand tops a media unit, not a low cabinet
WALL_TV_CABINET_PROBABILITY = 0.6  # a wall tv has a low media unit under it
TV_SPEAKERS_PROBABILITY = 0.4  # loudspeakers either side of the tv
SIDE_TABLE_PROBABILITY = 0.6  # a side table at a couch's (or armchair's) arm
FRONT_TABLE_PROBABILITY = 0.7  # a coffee table or a footstool in front of a couch
COFFEE_TABLE_PROBABILITY = 0.6  # in front of a couch: a coffee table rather than a footstool
DINING_BENCH_PROBABILITY = 0.3  # a dining table has a bench along one long side
END_CHAIRS_PROBABILITY = 0.5  # a long dining table also has a chair at each end
MONITOR_PROBABILITY = 0.6  # a monitor on a desk
FRIDGE_PROBABILITY = 0.85  # a kitchen run includes a fridge (when one fits beside sink and stove)
PLANT_CORNER_PROBABILITY = 0.6  # a plant stands in a corner rather than along a wall
TOILET_BIN_PROBABILITY = 0.8  # a bin beside the toilet
TALL_STOOL_PROBABILITY = 0.6  # stools are bar stools (a breakfast bar) rather than low ones
FLOOR_THING_CORNER_PROBABILITY = 0.3  # a floor thing (a basket, a bin ...) goes in a corner, not by a wall
STOOL_GAP_M = 0.12  # between stools in a row
# Free margin kept between a group and other objects (placement.GROUP_SPACING_M elsewhere).
SEATING_SPACING_M = 0.1  # around a couch or a dining set: room to sit down and get up
TOILET_SPACING_M = 0.12  # elbow room beside a toilet
RUG_SPACING_M = 0.1
PICTURE_SPACING_M, FLOOR_THING_SPACING_M = 0.03, 0.04
# Poses tried per placement (per variant): most for what a room is named for (bed, toilet), fewest for extras.
ATTEMPTS = {"bed": 60, "toilet": 60, "couch": 40, "desk set": 40, "vanity": 40, "wall item": 30, "plant": 30,
            "dining set": 25, "tv": 20, "kitchen run": 20, "bathtub": 20, "rug": 20, "stools": 15, "picture": 12,
            "floor thing": 10}


@dataclass(frozen=True)
class HouseShapes:
    """The goal-object shapes one house uses (its furniture style), drawn from its seed."""

    dining_chair: str
    desk_chair: str
    couches: tuple[str, ...]
    bed: str
    toilet: str
    plants: tuple[str, ...]
    pots: tuple[str, ...]

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "HouseShapes":
        def some(names: tuple[str, ...], most: int) -> tuple[str, ...]:
            k = int(rng.integers(1, most + 1))
            return tuple(names[i] for i in sorted(rng.choice(len(names), size=k, replace=False)))

        return cls(
            dining_chair=DINING_CHAIR_SHAPES[int(rng.integers(len(DINING_CHAIR_SHAPES)))],
            desk_chair=("office" if rng.random() < OFFICE_CHAIR_PROBABILITY
                        else DINING_CHAIR_SHAPES[int(rng.integers(len(DINING_CHAIR_SHAPES)))]),
            couches=some(se.COUCH_SHAPES, 2),
            bed=("framed", "platform")[int(rng.integers(2))],
            toilet=ob.TOILET_SHAPES[int(rng.integers(len(ob.TOILET_SHAPES)))],
            plants=some(ob.PLANT_SHAPES, 3),
            pots=some(ob.POT_SHAPES, 2),
        )

    def to_metadata(self) -> dict[str, object]:
        return {"chair": sorted({self.dining_chair, self.desk_chair, "armchair"}), "couch": list(self.couches),
                "bed": [self.bed, "bunk"], "toilet": [self.toilet], "tv": list(ob.TV_SHAPES), "potted plant": list(self.plants)}


@dataclass
class RoomContext:
    rng: np.random.Generator
    mats: HouseMaterials
    layout: RoomLayout
    shapes: HouseShapes
    state: dict[str, str] = field(default_factory=dict)

    def pick(self, names: tuple[str, ...]) -> str:
        return names[int(self.rng.integers(len(names)))]


def _bed(ctx: RoomContext) -> bool:
    """A bed with nightstands; a bench at its foot now and then."""
    rng, mats = ctx.rng, ctx.mats
    for double in (None, False):
        single = double is False or rng.random() < SINGLE_BED_PROBABILITY
        shape = "bunk" if single and rng.random() < BUNK_PROBABILITY else ctx.shapes.bed
        b = ob.bed(rng, mats, double=False if single else double, shape=shape)
        bbb = b.aabb()
        bw = bbb[3] - bbb[0]
        members = [Member(b)]
        n_stands = int(rng.choice(len(NIGHTSTAND_COUNT_WEIGHTS), p=NIGHTSTAND_COUNT_WEIGHTS))
        stand_sides = [-1, 1] if n_stands == 2 else [int(rng.choice([-1, 1]))] * n_stands
        for sx in stand_sides:
            ns = fu.nightstand(rng, mats)
            nw = ns.aabb()[3] - ns.aabb()[0]
            members.append(Member(ns, 0, (sx * (bw / 2 + NIGHTSTAND_GAP_M + nw / 2), 0.0, 0.0)))
        groups = [Group(members), Group(members[:1])]
        if rng.random() < BED_BENCH_PROBABILITY:
            foot = se.bench(rng, mats, width=min(bw, rng.uniform(0.9, 1.4)))
            groups.insert(0, Group([*members, Member(foot, 0, (0.0, bbb[4] + BED_FOOT_GAP_M, 0.0))]))
        for group in groups:
            if ctx.layout.place(rng, group, "wall", attempts=ATTEMPTS["bed"]):
                return True
    return False


def _tv(ctx: RoomContext) -> bool:
    """A tv facing the couch if there is one: on the wall above a low cabinet, or on a stand on
    a cabinet; loudspeakers beside it now and then."""
    rng = ctx.rng
    tries: list[tuple[str, ...]] = [SIDES]
    if "couch" in ctx.state:
        tries.insert(0, (OPPOSITE[ctx.state["couch"]],))
    on_wall = rng.random() < WALL_TV_PROBABILITY
    for sides in tries:
        for wall in (on_wall, not on_wall):
            # Under a wall tv only a low media unit fits (wall tvs hang from 0.75 m up).
            cab = fu.cabinet(rng, ctx.mats, "tv" if wall or rng.random() < STAND_TV_MEDIA_UNIT_PROBABILITY else "low")
            cbb = cab.aabb()
            if wall:
                tv = ob.tv_on_wall(rng)
                members = [Member(tv), Member(cab)] if rng.random() < WALL_TV_CABINET_PROBABILITY else [Member(tv)]
            else:
                tv = ob.tv_on_stand(rng, max_width=cbb[3] - cbb[0] - 0.1)
                depth = tv.aabb()[4]
                members = [Member(cab), Member(tv, 0, (0.0, (cbb[4] - depth) / 2, float(cab.support_height)))]
            groups = [Group(members)]
            if rng.random() < TV_SPEAKERS_PROBABILITY:
                sp = cl.speaker(rng, ctx.mats, tall=True)
                half = max(cbb[3], tv.aabb()[3]) + BESIDE_GAP_M + sp.aabb()[3]
                groups.insert(0, Group([*members, Member(sp, 0, (-half, 0.0, 0.0)), Member(sp, 0, (half, 0.0, 0.0))]))
            for group in groups:
                if ctx.layout.place(rng, group, "wall", attempts=ATTEMPTS["tv"], sides=sides):
                    return True
    return False


def _couch(ctx: RoomContext, category: str = "couch") -> bool:
    """A couch (or an armchair) with, often, a side table at an arm and a coffee table or a
    footstool in front."""
    rng, mats = ctx.rng, ctx.mats
    for width in (None, 1.45):
        if category == "couch":
            item = se.couch(rng, mats, width=width, shape=ctx.pick(ctx.shapes.couches))
        else:
            item = se.chair(rng, mats, "armchair")
        ibb = item.aabb()
        members = [Member(item)]
        if rng.random() < SIDE_TABLE_PROBABILITY:
            side = cl.coffee_table(rng, mats, side=True)
            sx = 1 if rng.random() < 0.5 else -1
            members.append(Member(side, 0, (sx * (ibb[3] + BESIDE_GAP_M + side.aabb()[3]), 0.0, 0.0)))
        groups = [Group(members, spacing=SEATING_SPACING_M), Group(members[:1], spacing=SEATING_SPACING_M)]
        if rng.random() < FRONT_TABLE_PROBABILITY:
            coffee = category == "couch" and rng.random() < COFFEE_TABLE_PROBABILITY
            front = cl.coffee_table(rng, mats) if coffee else se.ottoman(rng, mats)
            gap = ibb[4] + rng.uniform(*FRONT_GAP_RANGE_M)
            groups.insert(0, Group([*members, Member(front, 0, (0.0, gap, 0.0))], spacing=SEATING_SPACING_M))
        for group in groups:
            placed = ctx.layout.place(rng, group, "wall", attempts=ATTEMPTS["couch"])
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
        chair = se.chair(rng, mats, ctx.shapes.dining_chair)
        tw = table.aabb()[3] - table.aabb()[0]
        per_side = int(np.clip((tw + 0.1) // 0.62, 1, 3))
        bench = se.bench(rng, mats, width=tw * 0.9) if not small and rng.random() < DINING_BENCH_PROBABILITY else None
        for n_side, ends in ((per_side, tw > 1.3 and rng.random() < END_CHAIRS_PROBABILITY), (per_side, False), (1, False)):
            members = _chairs_around(table, chair, n_side, ends)
            if bench is not None:  # a bench along one long side instead of its chairs
                cd = chair.aabb()[4]
                y = 2 * cd + 2 * CHAIR_GAP_M + table.aabb()[4] - cd
                members = [m for m in members if m.turn != 2] + [Member(bench, 2, (0.0, y + bench.aabb()[4], 0.0))]
            group = Group(members, spacing=SEATING_SPACING_M)
            if ctx.layout.place(rng, group, "free", attempts=ATTEMPTS["dining set"], margin=0.3):
                return True
    return False


def _desk_set(ctx: RoomContext) -> bool:
    rng, mats = ctx.rng, ctx.mats
    for _ in range(2):
        desk = fu.desk(rng, mats)
        chair = se.chair(rng, mats, ctx.shapes.desk_chair)
        dd, cd = desk.aabb()[4], chair.aabb()[4]
        members = [Member(desk), Member(chair, 2, (rng.uniform(-0.15, 0.15), dd + CHAIR_GAP_M + cd, 0.0))]
        if rng.random() < MONITOR_PROBABILITY:  # a monitor on the desk, at the back
            members.append(Member(cl.monitor(rng, mats), 0, (rng.uniform(-0.2, 0.2), 0.02, float(desk.support_height))))
        if ctx.layout.place(rng, Group(members), "wall", attempts=ATTEMPTS["desk set"]):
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
        fridge = fu.refrigerator(rng, mats) if rng.random() < FRIDGE_PROBABILITY else None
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
        seq = ([fridge] if fridge is not None else []) + counters[:1] + [core[0]] + counters[1:2] + [core[1]] + counters[2:]
        if rng.random() < 0.5:
            seq = seq[::-1]
        members, x = [], 0.0
        for it in seq:
            w = it.aabb()[3] - it.aabb()[0]
            members.append(Member(it, 0, (x + w / 2, 0.0, 0.0)))
            x += w
        if ctx.layout.place(rng, Group(members), "wall", attempts=ATTEMPTS["kitchen run"], sides=(side,), window=spans[side]):
            return True
    return False


def _bathtub(ctx: RoomContext) -> bool:
    r = ctx.layout.interior
    for _ in range(2):
        longest = max(r.width, r.depth) - 0.02
        if longest < 1.4:
            return False
        tub = fu.bathtub(ctx.rng, ctx.mats, length=min(ctx.rng.uniform(1.5, 1.8), longest))
        if ctx.layout.place(ctx.rng, Group.of(tub), "corner", attempts=ATTEMPTS["bathtub"]):
            return True
    return False


def _plant(ctx: RoomContext) -> bool:
    mode = "corner" if ctx.rng.random() < PLANT_CORNER_PROBABILITY else "wall"
    plant = ob.potted_plant(ctx.rng, ctx.mats, ctx.pick(ctx.shapes.plants), ctx.pick(ctx.shapes.pots))
    return bool(ctx.layout.place(ctx.rng, Group.of(plant), mode, attempts=ATTEMPTS["plant"]))


def _toilet(ctx: RoomContext) -> bool:
    """A toilet against a wall, usually with a bin beside it."""
    rng = ctx.rng
    toilet = ob.toilet(rng, ctx.mats, ctx.shapes.toilet)
    groups = [Group.of(toilet, spacing=TOILET_SPACING_M)]
    if rng.random() < TOILET_BIN_PROBABILITY:
        b = cl.waste_bin(rng, ctx.mats)
        sx = 1 if rng.random() < 0.5 else -1
        offset = (sx * (toilet.aabb()[3] + BESIDE_GAP_M + b.aabb()[3]), 0.0, 0.0)
        groups.insert(0, Group([Member(toilet), Member(b, 0, offset)], spacing=TOILET_SPACING_M))
    return any(ctx.layout.place(rng, g, "wall", attempts=ATTEMPTS["toilet"]) for g in groups)


def _stools(ctx: RoomContext) -> bool:
    """One to three stools in a row against a wall (a breakfast bar, spare seats)."""
    rng = ctx.rng
    tall = rng.random() < TALL_STOOL_PROBABILITY
    stool = se.stool(rng, ctx.mats, tall=tall)
    step = stool.aabb()[3] * 2 + STOOL_GAP_M
    for n in range(int(rng.integers(1, 4)), 0, -1):
        members = [Member(stool, 0, (i * step, 0.0, 0.0)) for i in range(n)]
        if ctx.layout.place(rng, Group(members), "wall", attempts=ATTEMPTS["stools"]):
            return True
    return False


def _rug(ctx: RoomContext) -> bool:
    r = ctx.layout.interior
    if min(r.width, r.depth) - 0.8 < fu.RUG_MIN_SIDE_M:
        return False
    item = fu.rug(ctx.rng, ctx.mats, max_w=max(r.width, r.depth) - 0.8, max_d=min(r.width, r.depth) - 0.8)
    return bool(ctx.layout.place(ctx.rng, Group.of(item, spacing=RUG_SPACING_M), "free", attempts=ATTEMPTS["rug"], margin=0.3))


def picture(ctx: RoomContext, mirror: bool = False) -> bool:
    """A picture or mirror on a free stretch of wall (above low furniture is fine)."""
    group = Group.of(cl.picture(ctx.rng, ctx.mats, mirror=mirror), spacing=PICTURE_SPACING_M)
    return bool(ctx.layout.place(ctx.rng, group, "wall", attempts=ATTEMPTS["picture"]))


def on_surface(ctx: RoomContext, kinds: dict[str, float]) -> bool:
    """One small thing of a kind drawn from ``kinds`` (weights) on some table, counter or top."""
    names = sorted(kinds)
    p = np.array([kinds[n] for n in names])
    build = cl.ON_SURFACES[names[int(ctx.rng.choice(len(names), p=p / p.sum()))]]
    return ctx.layout.place_on(ctx.rng, build(ctx.rng, ctx.mats)) is not None


def on_floor(ctx: RoomContext, kinds: dict[str, float]) -> bool:
    """One floor thing of a kind drawn from ``kinds`` (weights), by a wall or in a corner."""
    names = sorted(kinds)
    p = np.array([kinds[n] for n in names])
    build = cl.ON_FLOORS[names[int(ctx.rng.choice(len(names), p=p / p.sum()))]]
    mode = "corner" if ctx.rng.random() < FLOOR_THING_CORNER_PROBABILITY else "wall"
    group = Group.of(build(ctx.rng, ctx.mats), spacing=FLOOR_THING_SPACING_M)
    return bool(ctx.layout.place(ctx.rng, group, mode, attempts=ATTEMPTS["floor thing"]))


def _wall_item(build: Callable[[RoomContext], ob.Item], spacing: float = GROUP_SPACING_M,
               attempts: int = ATTEMPTS["wall item"]) -> Callable[[RoomContext], bool]:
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
    "toilet": _toilet,
    "stools": _stools,
    "bench": _wall_item(lambda c: se.bench(c.rng, c.mats)),
    "floor lamp": _wall_item(lambda c: cl.floor_lamp(c.rng, c.mats)),
    "speaker": _wall_item(lambda c: cl.speaker(c.rng, c.mats, tall=True)),
    "coffee table": _wall_item(lambda c: cl.coffee_table(c.rng, c.mats, side=True)),
    "vanity": _wall_item(lambda c: fu.bathroom_sink(c.rng, c.mats), attempts=ATTEMPTS["vanity"]),
    "wardrobe": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "tall")),
    "dresser": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "low")),
    "cabinet": _wall_item(lambda c: fu.cabinet(c.rng, c.mats, "low")),
    "shelf": _wall_item(lambda c: fu.shelf(c.rng, c.mats)),
    "chair": _wall_item(lambda c: se.chair(c.rng, c.mats, c.pick((c.shapes.dining_chair, c.shapes.desk_chair)))),
}


