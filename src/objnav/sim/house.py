"""Procedural houses (in the spirit of ProcTHOR): floor plan, walls, doors, furniture.

``generate_house(seed)`` is deterministic: every random draw comes from
``numpy.random.default_rng(seed)`` (split into independent streams for the plan, the
materials and the furniture, so one stage's draws never shift another's). The result is
a :class:`~objnav.sim.scene.Scene` with Z up and the floor at z = 0; rooms and doors go
into ``Scene.rooms`` / ``Scene.doors``.

Structure: one floor quad (normal +z) and one ceiling quad (normal -z) per room; walls
are boxes centred on the room boundaries, split where the neighbouring room changes so
each side carries the paint of the room it faces; each doorway has two jambs, a head
and a lintel up to the ceiling (category "door frame").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from objnav.sim.floorplan import FloorPlan, PlanDoor, generate_floorplan
from objnav.sim.furnish import furnish
from objnav.sim.recipes import HouseShapes
from objnav.sim.materials import HouseMaterials, choose_materials
from objnav.sim.plan_geometry import PLAN_EPS_M, PLAN_ROUND_DIGITS
from objnav.sim.scene import Door, Room, Scene, SceneBuilder
from objnav.sim.lighting import METADATA_KEY as LIGHTING_KEY
from objnav.sim.lighting import draw_lighting
from objnav.sim.shapes import box
from objnav.sim.textures import TEXTURE_ID

GENERATOR_NAME = "objnav.sim.house"
GENERATOR_VERSION = 2  # 2: clutter, goal shape variants, textures, per-house lighting, larger homes
PAINT = TEXTURE_ID["paint"]
FRAME_PROTRUSION_M = 0.015  # door jambs stand this far proud of the wall faces
HEAD_CASING_M = 0.05  # height of the frame head under the lintel
FRAME_RGB_CHOICES = ((238, 236, 230), (120, 86, 60), (60, 60, 62), (182, 150, 110))
STRUCTURE_JITTER = 2.0
MIN_ROOMS = 1  # a house has at least one room
MAX_ROOMS = 12  # the room-type caps in objnav.sim.floorplan allow no more
# What HouseConfig.validate accepts: the span of real homes, wider than the defaults.
WALL_THICKNESS_LIMITS_M = (0.02, 0.5)  # a thin partition to a thick masonry wall
WALL_HEIGHT_LIMITS_M = (2.0, 5.0)  # below 2 m nobody stands up; above 5 m is a double-height hall
DOOR_WIDTH_LIMITS_M = (0.5, 2.0)  # a closet door to a pair of double doors (clear opening)
DOOR_HEIGHT_LIMITS_M = (1.5, 3.0)  # a low cellar door to a tall period doorway
AREA_LIMITS_M2 = (10.0, 2000.0)  # interior area: a tiny studio to a mansion (both area ranges)
CLUTTER_PER_ROOM_LIMITS = (0, 10)  # extra clutter pieces per room; more no longer fits a room


@dataclass
class HouseConfig:
    """Knobs of the house generator; the defaults follow SPEC section 2."""

    min_rooms: int = 3
    max_rooms: int = 10
    wall_height_range_m: tuple[float, float] = (2.4, 3.0)
    wall_thickness_m: float = 0.1
    door_width_range_m: tuple[float, float] = (0.8, 1.2)  # clear opening
    door_height_range_m: tuple[float, float] = (2.0, 2.1)
    door_corner_margin_m: float = 0.3  # no door frame closer than this to a wall corner
    door_frame_width_m: float = 0.04  # jamb width on each side of the opening
    door_clearance_m: float = 1.0  # kept free of objects in front of a door, both sides
    extra_loop_probability: float = 0.3  # chance that a non-tree shared wall gets a door
    l_shape_probability: float = 0.3
    hallway_probability: float = 0.35  # for houses of HALLWAY_MIN_ROOMS (6) rooms or more (floorplan)
    interior_area_range_m2: tuple[float, float] = (95.0, 360.0)  # navigable is about half (with clutter)
    large_home_probability: float = 0.1  # a house is drawn from the larger range instead
    large_home_area_range_m2: tuple[float, float] = (280.0, 380.0)  # navigable up to about 250 m2
    clutter_per_room_range: tuple[int, int] = (0, 2)  # extra plants, cabinets, shelves, chairs

    def validate(self) -> None:
        def ordered(name: str, limits: tuple[float, float], low_limit: float) -> None:
            lo, hi = limits
            value = getattr(self, name)
            if len(value) != 2 or not low_limit <= value[0] <= value[1]:
                raise ValueError(f"house.{name} must be [low, high] with {low_limit} <= low <= high, got {value}")
            if value[1] > hi or value[0] < lo:
                raise ValueError(f"house.{name} must lie within [{lo}, {hi}], got {value}")

        if not MIN_ROOMS <= self.min_rooms <= self.max_rooms:
            raise ValueError(
                f"house.min_rooms and house.max_rooms need {MIN_ROOMS} <= min <= max, got {self.min_rooms}, "
                f"{self.max_rooms}"
            )
        if self.max_rooms > MAX_ROOMS:
            raise ValueError(f"house.max_rooms must be at most {MAX_ROOMS}, got {self.max_rooms}")
        t_lo, t_hi = WALL_THICKNESS_LIMITS_M
        if not t_lo <= self.wall_thickness_m <= t_hi:
            raise ValueError(f"house.wall_thickness_m must be in [{t_lo}, {t_hi}], got {self.wall_thickness_m}")
        ordered("wall_height_range_m", WALL_HEIGHT_LIMITS_M, 0.0)
        ordered("door_width_range_m", DOOR_WIDTH_LIMITS_M, 0.0)
        ordered("door_height_range_m", DOOR_HEIGHT_LIMITS_M, 0.0)
        ordered("interior_area_range_m2", AREA_LIMITS_M2, 0.0)
        ordered("large_home_area_range_m2", AREA_LIMITS_M2, 0.0)
        ordered("clutter_per_room_range", CLUTTER_PER_ROOM_LIMITS, 0)
        if self.door_height_range_m[1] + HEAD_CASING_M >= self.wall_height_range_m[0]:
            raise ValueError(
                "house.door_height_range_m must stay below house.wall_height_range_m (room for the lintel)"
            )
        for name in ("extra_loop_probability", "l_shape_probability", "hallway_probability", "large_home_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"house.{name} must be a probability in [0, 1], got {getattr(self, name)}")
        for name in ("door_corner_margin_m", "door_frame_width_m", "door_clearance_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"house.{name} must be >= 0, got {getattr(self, name)}")


def _quad(x0: float, y0: float, x1: float, y1: float, z: float, up: bool) -> tuple[np.ndarray, np.ndarray]:
    verts = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
    faces = np.array([[0, 1, 2], [0, 2, 3]]) if up else np.array([[0, 2, 1], [0, 3, 2]])
    return verts, faces


def _key(v: float) -> float:
    """A plan coordinate as a set or dict key: rounded, so float noise does not split one line."""
    return round(v, PLAN_ROUND_DIGITS)


def _room_at(plan: FloorPlan, axis: str, coord: float, t: float, side: int) -> int | None:
    """Room on the ``side`` (-1 / +1) of the wall line ``coord`` at position ``t`` along it."""
    for i, r in enumerate(plan.rects):
        if (axis == "x" and r.x0 - PLAN_EPS_M <= t <= r.x1 + PLAN_EPS_M
                and abs((r.y1 if side < 0 else r.y0) - coord) < PLAN_EPS_M):
            return i
        if (axis == "y" and r.y0 - PLAN_EPS_M <= t <= r.y1 + PLAN_EPS_M
                and abs((r.x1 if side < 0 else r.x0) - coord) < PLAN_EPS_M):
            return i
    return None


def _wall_runs(plan: FloorPlan) -> list[tuple[str, float, float, float]]:
    """Elementary wall intervals (axis, line coordinate, start, end) where a room changes."""
    runs = []
    for axis in ("x", "y"):
        lines = sorted({_key(v) for r in plan.rects for v in ((r.y0, r.y1) if axis == "x" else (r.x0, r.x1))})
        for coord in lines:
            cuts = set()
            for r in plan.rects:
                on_line = (
                    (abs(r.y0 - coord) < PLAN_EPS_M or abs(r.y1 - coord) < PLAN_EPS_M)
                    if axis == "x"
                    else (abs(r.x0 - coord) < PLAN_EPS_M or abs(r.x1 - coord) < PLAN_EPS_M)
                )
                if on_line:
                    cuts.update((_key(r.x0), _key(r.x1)) if axis == "x" else (_key(r.y0), _key(r.y1)))
            cuts_sorted = sorted(cuts)
            for a, b in zip(cuts_sorted[:-1], cuts_sorted[1:]):
                mid = (a + b) / 2
                if _room_at(plan, axis, coord, mid, -1) is not None or _room_at(plan, axis, coord, mid, +1) is not None:
                    runs.append((axis, coord, a, b))
    return runs


def _side_colors(
    mats: HouseMaterials, axis: str, minus: int | None, plus: int | None, bottom_rgb: object = None
) -> np.ndarray:
    """Box side colours (bottom, top, -y, +y, -x, +x) for a wall between two rooms."""
    cm, cp = np.array(mats.wall_rgb(minus), float), np.array(mats.wall_rgb(plus), float)
    inner = cm if minus is not None else cp
    bottom = inner if bottom_rgb is None else np.asarray(bottom_rgb, float)
    if axis == "x":
        return np.stack([bottom, inner, cm, cp, inner, inner])
    return np.stack([bottom, inner, inner, inner, cm, cp])


def _side_textures(mats: HouseMaterials, axis: str, minus: int | None, plus: int | None) -> np.ndarray:
    """Per-face texture ids of a wall box without its bottom (sides as in :func:`_side_colors`)."""
    tm, tp = mats.wall_texture(minus), mats.wall_texture(plus)
    inner = tm if minus is not None else tp
    sides = [inner, inner, tm, tp, inner, inner] if axis == "x" else [inner, inner, inner, inner, tm, tp]
    return np.repeat(np.asarray(sides, dtype=np.uint8), 2)[2:]


def _along_box(axis: str, coord: float, a: float, b: float, half: float, z0: float, z1: float) -> tuple[tuple, tuple]:
    if axis == "x":
        return (a, coord - half, z0), (b, coord + half, z1)
    return (coord - half, a, z0), (coord + half, b, z1)


def _build_structure(
    builder: SceneBuilder,
    rng: np.random.Generator,
    plan: FloorPlan,
    mats: HouseMaterials,
    cfg: HouseConfig,
    height: float,
) -> None:
    t = cfg.wall_thickness_m
    for i, r in enumerate(plan.rects):
        iid = builder.new_instance("floor", i)
        v, f = _quad(r.x0, r.y0, r.x1, r.y1, 0.0, up=True)
        builder.add(v, f, np.array(mats.floor_rgb(i)) + rng.normal(0, STRUCTURE_JITTER, 3), iid,
                    mats.floor_texture(i))
        iid = builder.new_instance("ceiling", i)
        v, f = _quad(r.x0, r.y0, r.x1, r.y1, height, up=False)
        builder.add(v, f, mats.ceiling_rgb(), iid, PAINT)
    gaps: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for d in plan.doors:
        c_along, coord = (d.center[0], d.center[1]) if d.axis == "x" else (d.center[1], d.center[0])
        half_gap = d.width / 2 + cfg.door_frame_width_m
        gaps.setdefault((d.axis, _key(coord)), []).append((c_along - half_gap, c_along + half_gap))
    pieces = []
    for axis, coord, a, b in _wall_runs(plan):
        segs = [(a, b)]
        for g0, g1 in gaps.get((axis, coord), []):
            segs = [s for lo, hi in segs for s in ((lo, min(hi, g0)), (max(lo, g1), hi)) if s[1] - s[0] > PLAN_EPS_M]
        mid = (a + b) / 2
        for lo, hi in segs:
            pieces.append(
                (axis, coord, lo, hi, _room_at(plan, axis, coord, mid, -1), _room_at(plan, axis, coord, mid, +1))
            )
    door_ends = {(ax, c, _key(e)) for (ax, c), gl in gaps.items() for g in gl for e in g}
    for axis, coord, lo, hi, minus, plus in pieces:
        if axis == "x":  # x walls close the corners: extend ends that meet no other x wall or door
            line = [p for p in pieces if p[0] == "x" and abs(p[1] - coord) < PLAN_EPS_M]
            key = _key(coord)
            if not any(abs(p[3] - lo) < PLAN_EPS_M for p in line) and (axis, key, _key(lo)) not in door_ends:
                lo -= t / 2
            if not any(abs(p[2] - hi) < PLAN_EPS_M for p in line) and (axis, key, _key(hi)) not in door_ends:
                hi += t / 2
        iid = builder.new_instance("wall", minus if minus is not None else plus)
        p0, p1 = _along_box(axis, coord, lo, hi, t / 2, 0.0, height)
        wall = box(p0, p1, _side_colors(mats, axis, minus, plus), rng, STRUCTURE_JITTER, bottom=False)
        builder.add(wall.vertices, wall.faces, wall.colors, iid, _side_textures(mats, axis, minus, plus))
    frame_rgb = np.array(FRAME_RGB_CHOICES[int(rng.integers(len(FRAME_RGB_CHOICES)))], float)
    for d in plan.doors:
        _build_door(builder, rng, plan, mats, cfg, d, height, frame_rgb)


def _build_door(
    builder: SceneBuilder,
    rng: np.random.Generator,
    plan: FloorPlan,
    mats: HouseMaterials,
    cfg: HouseConfig,
    d: PlanDoor,
    height: float,
    frame_rgb: np.ndarray,
) -> None:
    """Two jambs, a head casing and a lintel up to the ceiling: the wall is closed above."""
    t, jw = cfg.wall_thickness_m, cfg.door_frame_width_m
    c_along, coord = (d.center[0], d.center[1]) if d.axis == "x" else (d.center[1], d.center[0])
    g0, g1 = c_along - d.width / 2 - jw, c_along + d.width / 2 + jw
    door_h = float(rng.uniform(*cfg.door_height_range_m))
    minus = _room_at(plan, d.axis, coord, c_along, -1)
    plus = _room_at(plan, d.axis, coord, c_along, +1)
    iid = builder.new_instance("door frame", None)
    frame_half = t / 2 + FRAME_PROTRUSION_M
    for a, b in ((g0, g0 + jw), (g1 - jw, g1)):
        jamb = box(*_along_box(d.axis, coord, a, b, frame_half, 0.0, door_h), frame_rgb, rng, STRUCTURE_JITTER,
                   bottom=False)
        builder.add(jamb.vertices, jamb.faces, jamb.colors, iid, PAINT)
    head = box(*_along_box(d.axis, coord, g0, g1, frame_half, door_h, door_h + HEAD_CASING_M), frame_rgb, rng,
               STRUCTURE_JITTER)
    builder.add(head.vertices, head.faces, head.colors, iid, PAINT)
    lintel = _along_box(d.axis, coord, g0, g1, t / 2, door_h + HEAD_CASING_M, height)
    lintel_part = box(*lintel, _side_colors(mats, d.axis, minus, plus), rng, STRUCTURE_JITTER, bottom=False)
    builder.add(lintel_part.vertices, lintel_part.faces, lintel_part.colors, iid,
                _side_textures(mats, d.axis, minus, plus))


def generate_house(seed: int, name: str | None = None, config: HouseConfig | None = None) -> Scene:
    """Generate the house of ``seed``: same seed, bit-identical scene."""
    cfg = config or HouseConfig()
    cfg.validate()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"house seed must be a non-negative integer, got {seed!r}")
    plan_rng, mat_rng, furn_rng, struct_rng, light_rng, shape_rng = np.random.default_rng(int(seed)).spawn(6)
    plan = generate_floorplan(plan_rng, cfg)
    height = round(float(plan_rng.uniform(*cfg.wall_height_range_m)), 3)
    mats = choose_materials(mat_rng, plan.room_types)
    builder = SceneBuilder(name or f"house_{int(seed):05d}")
    _build_structure(builder, struct_rng, plan, mats, cfg, height)
    shapes = HouseShapes.draw(shape_rng)
    for placed in furnish(furn_rng, plan, mats, cfg, shapes):
        iid = builder.new_instance(placed.item.category, placed.room_id)
        for part in placed.item.parts:
            builder.add(part.vertices, part.faces, part.colors, iid, part.texture)
    rooms = [
        Room(room_id=i, room_type=rt, polygon=r.polygon()) for i, (rt, r) in enumerate(zip(plan.room_types, plan.rects))
    ]
    doors = [Door(center=d.center, width=d.width, axis=d.axis, rooms=d.rooms) for d in plan.doors]
    metadata = {
        "generator": GENERATOR_NAME,
        "version": GENERATOR_VERSION,
        "seed": int(seed),
        "wall_height": height,
        "wall_thickness": cfg.wall_thickness_m,
        "shape": plan.shape,
        "interior_area": round(sum(r.area for r in plan.rects), 4),
        "materials": mats.to_metadata(),
        LIGHTING_KEY: draw_lighting(light_rng).to_metadata(),
        "shapes": shapes.to_metadata(),
    }
    return builder.build(rooms=rooms, doors=doors, floor_height=0.0, metadata=metadata)

