"""Floor plans: which rooms a house has, how large, and a plan of them that all connect.

Room types and counts are drawn (core rooms, then weighted extras), room areas per type
with a house-wide spaciousness, then :func:`generate_floorplan` draws layouts
(:mod:`objnav.sim.plan_layout`, recursive subdivision) and doors
(:mod:`objnav.sim.plan_doors`, a spanning tree plus loops) until every room is plausible
and reachable. The plan's shapes live in :mod:`objnav.sim.plan_geometry` and are
re-exported here. All randomness comes from the caller's ``rng``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from objnav.sim.plan_doors import place_doors
from objnav.sim.plan_geometry import PLAN_EPS_M, FloorPlan, PlanDoor, Rect
from objnav.sim.plan_layout import LayoutFailed, layout_rooms

if TYPE_CHECKING:
    from objnav.sim.house import HouseConfig

__all__ = ["FloorPlan", "PlanDoor", "Rect", "ROOM_TYPES", "ROOM_MIN_SIDE_M", "MAX_ASPECT", "choose_room_types",
           "sample_room_count", "generate_floorplan"]

ROOM_TYPES: tuple[str, ...] = ("bedroom", "bathroom", "kitchen", "living room", "dining room", "office", "hallway")
ROOM_AREA_RANGE_M2: dict[str, tuple[float, float]] = {
    "bedroom": (10.0, 20.0),
    "bathroom": (4.0, 9.0),
    "kitchen": (9.0, 18.0),
    "living room": (18.0, 36.0),
    "dining room": (10.0, 18.0),
    "office": (8.0, 14.0),
    "hallway": (5.0, 12.0),  # corridors take their area from the plan's width
}
ROOM_MIN_SIDE_M: dict[str, float] = {
    "bedroom": 2.6,
    "bathroom": 1.7,
    "kitchen": 2.4,
    "living room": 3.0,
    "dining room": 2.8,
    "office": 2.3,
    "hallway": 1.1,
}
MAX_ASPECT = 2.6  # rooms (bar hallways) longer than this look like corridors
LARGE_HOME_MIN_ROOMS = 8
SPACIOUSNESS_RANGE = (1.0, 1.45)  # some homes have bigger rooms than others (bathrooms excepted)
# Extra rooms beyond the core ones, with draw weights and a cap per house.
EXTRA_ROOMS: tuple[tuple[str, float, int], ...] = (
    ("bedroom", 0.4, 5),
    ("bathroom", 0.18, 3),
    ("dining room", 0.16, 1),
    ("office", 0.16, 2),
)
ROOM_COUNT_MODE = 5.5  # room counts are drawn around this (ProcTHOR houses are small-ish)
ROOM_COUNT_SPREAD = 2.2
LAYOUT_ATTEMPTS = 200
ATTEMPTS_PER_ROOM_COUNT = 40  # after this many failures, drop one extra room
# A home this small is sometimes a studio-ish flat: living room, kitchen and bathroom, no bedroom.
STUDIO_ROOMS = 3
STUDIO_PROBABILITY = 0.3
HALLWAY_MIN_ROOMS = 6  # only homes of this many rooms or more get a corridor; smaller ones open room to room


def choose_room_types(rng: np.random.Generator, n: int) -> list[str]:
    """Core rooms first (living room, bedroom, bathroom, kitchen), then weighted extras."""
    core = ["living room", "bedroom", "bathroom", "kitchen"]
    types = core[: max(1, min(n, len(core)))]
    if n == STUDIO_ROOMS and rng.random() < STUDIO_PROBABILITY:  # kitchen instead of the bedroom
        types = ["living room", "kitchen", "bathroom"]
    names = [e[0] for e in EXTRA_ROOMS]
    weights = np.array([e[1] for e in EXTRA_ROOMS])
    caps = {e[0]: e[2] for e in EXTRA_ROOMS}
    while len(types) < n:
        ok = np.array([types.count(nm) < caps[nm] for nm in names], dtype=bool)
        p = np.where(ok, weights, 0.0)
        types.append(names[int(rng.choice(len(names), p=p / p.sum()))])
    return types


def sample_room_count(rng: np.random.Generator, cfg: HouseConfig) -> int:
    counts = np.arange(cfg.min_rooms, cfg.max_rooms + 1)
    w = np.exp(-0.5 * ((counts - ROOM_COUNT_MODE) / ROOM_COUNT_SPREAD) ** 2)
    return int(counts[rng.choice(len(counts), p=w / w.sum())])


def _rooms_ok(types: list[str], rects: list[Rect]) -> bool:
    for t, r in zip(types, rects):
        short, long = min(r.width, r.depth), max(r.width, r.depth)
        if short < ROOM_MIN_SIDE_M[t] - PLAN_EPS_M:
            return False
        if t != "hallway" and long / short > MAX_ASPECT:
            return False
    return True


def _sample_areas(rng: np.random.Generator, types: list[str], cfg: HouseConfig, large: bool = False) -> list[float]:
    """Room areas: per-type draws, a house-wide spaciousness, then clipped to the config's range."""
    spacious = float(rng.uniform(*SPACIOUSNESS_RANGE))
    areas = [float(rng.uniform(*ROOM_AREA_RANGE_M2[t])) for t in types]
    lo, hi = cfg.interior_area_range_m2
    total = sum(areas)
    target = float(np.clip(total * spacious, lo, hi))
    if large:  # the tail of larger homes
        target = float(rng.uniform(*cfg.large_home_area_range_m2))
    scale = target / total
    # Growing a small house: bathrooms stay small, the other rooms take the area.
    # (in a large home they grow a little too, or they end up as slivers beside big rooms).
    if scale > 1.0:
        bath = float(np.sqrt(scale)) if large else 1.0
        fixed = sum(a * bath for a, t in zip(areas, types) if t == "bathroom")
        grow = (total * scale - fixed) / max(total - fixed / bath, 1e-9)
        return [a * bath if t == "bathroom" else a * grow for a, t in zip(areas, types)]
    return [a * scale for a in areas]


def generate_floorplan(rng: np.random.Generator, cfg: HouseConfig) -> FloorPlan:
    """Draw room types, areas and a layout until the rooms are plausible and all connect."""
    large = rng.random() < cfg.large_home_probability  # large homes have more rooms, not only bigger ones
    n = int(rng.integers(min(LARGE_HOME_MIN_ROOMS, cfg.max_rooms), cfg.max_rooms + 1)) if large else sample_room_count(rng, cfg)
    types = choose_room_types(rng, n)
    if n >= HALLWAY_MIN_ROOMS and rng.random() < cfg.hallway_probability:
        types[-1] = "hallway"
    for attempt in range(LAYOUT_ATTEMPTS):
        if attempt and attempt % ATTEMPTS_PER_ROOM_COUNT == 0:
            if len(types) > cfg.min_rooms:
                types = types[:-1]
            elif len(types) >= HALLWAY_MIN_ROOMS and "hallway" not in types:  # a fixed count: a corridor helps
                types[-1] = "hallway"
        areas = _sample_areas(rng, types, cfg, large)
        try:
            rects, shape = layout_rooms(rng, types, areas, cfg)
        except LayoutFailed:
            continue
        if not _rooms_ok(types, rects):
            continue
        doors = place_doors(rng, types, rects, cfg, strict=attempt < LAYOUT_ATTEMPTS // 2)
        if doors is not None:
            return FloorPlan(room_types=list(types), rects=rects, doors=doors, shape=shape)
    raise RuntimeError(f"no valid floor plan after {LAYOUT_ATTEMPTS} draws (room types {types})")
