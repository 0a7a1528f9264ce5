"""Houses v2: clutter, look-alikes beside goals, goal shape variants, textures and lighting."""

from __future__ import annotations

import numpy as np
import pytest

from objnav.embodiment import Embodiment
from objnav.sim import objects as ob
from objnav.sim import seating as se
from objnav.sim.categories import GOAL_CATEGORIES
from objnav.sim.config import SimConfig
from objnav.sim.gltf_io import load_scene, save_scene
from objnav.sim.house import generate_house
from objnav.sim.lighting import Lighting
from objnav.sim.materials import choose_materials
from objnav.sim.navgrid import NavGrid
from objnav.sim.pictures import best_view
from objnav.sim.recipes import HouseShapes
from objnav.sim.render import Renderer
from objnav.sim.scene import Scene
from objnav.sim.textures import TEXTURE_ID, TEXTURES

SEEDS = (3, 5, 8, 200_001)
EYE = Embodiment().camera_height_m
NEAR_M = 1.0  # a look-alike "beside" its goal: footprints at most this far apart
MIN_OBJECTS_PER_ROOM = 20


@pytest.fixture(scope="module")
def houses() -> dict[int, Scene]:
    return {s: generate_house(s) for s in SEEDS}


def _gap(a, b) -> float:
    """Distance between two objects' footprints (0 when they touch or overlap)."""
    dx = max(a.bounds_min[0] - b.bounds_max[0], b.bounds_min[0] - a.bounds_max[0], 0.0)
    dy = max(a.bounds_min[1] - b.bounds_max[1], b.bounds_min[1] - a.bounds_max[1], 0.0)
    return float(np.hypot(dx, dy))


def test_rooms_hold_tens_of_objects_most_of_them_not_goals(houses: dict[int, Scene]) -> None:
    per_room, goals, kinds = [], 0, set()
    for s in houses.values():
        per_room += [sum(o.room_id == r.room_id for o in s.objects) for r in s.rooms]
        goals += sum(o.category in GOAL_CATEGORIES for o in s.objects)
        kinds |= {o.category for o in s.objects if o.category not in GOAL_CATEGORIES}
    total = sum(per_room)
    assert total / len(per_room) >= MIN_OBJECTS_PER_ROOM
    assert goals / total < 0.25
    assert {"lamp", "box", "books", "toy", "bin", "laundry", "bag", "picture", "stool"} & kinds >= {
        "lamp", "box", "books", "bin", "picture"}
    assert len(kinds) >= 20


def test_small_things_stand_on_surfaces_or_the_floor(houses: dict[int, Scene]) -> None:
    """Every object rests on the floor, on another object's top, or hangs on a wall."""
    for s in houses.values():
        tops = [o.bounds_max[2] for o in s.objects]
        for o in s.objects:
            z = o.bounds_min[2]
            if z < 1e-3 or o.category in ("picture", "mirror", "tv"):
                continue
            assert any(abs(z - t) < 0.02 or abs(z - (t - 0.02)) < 0.03 for t in tops), (s.name, o.category, z)


def test_look_alikes_stand_beside_their_goals(houses: dict[int, Scene]) -> None:
    scenes = list(houses.values())
    pairs = {"toilet": ("bin",), "couch": ("coffee table", "ottoman"), "tv": ("cabinet", "speaker")}
    for goal, alikes in pairs.items():
        found = [any(_gap(g, o) <= NEAR_M for o in s.objects if o.category in alikes and o.room_id == g.room_id)
                 for s in scenes for g in s.objects_of(goal)]
        assert found and np.mean(found) >= 0.5, (goal, found)
    seats = [o for s in scenes for o in s.objects if o.category in ("stool", "bench", "ottoman")]
    assert len(seats) >= 3  # the chair/couch look-alikes exist


@pytest.mark.parametrize(
    ("build", "shapes"),
    [
        (lambda r, m, sh: se.chair(r, m, sh), se.CHAIR_SHAPES),
        (lambda r, m, sh: se.couch(r, m, shape=sh), se.COUCH_SHAPES),
        (lambda r, m, sh: ob.bed(r, m, shape=sh), ob.BED_SHAPES),
        (lambda r, m, sh: ob.toilet(r, m, sh), ob.TOILET_SHAPES),
        (lambda r, m, sh: ob.potted_plant(r, m, sh), ob.PLANT_SHAPES),
        (lambda r, m, sh: ob.tv_on_wall(r) if sh == "wall" else ob.tv_on_stand(r, feet=sh == "feet"), ob.TV_SHAPES),
    ],
)
def test_every_goal_category_has_several_shapes(build, shapes) -> None:
    """Shapes differ in their parts or proportions (same draws): parts, triangles, height / width."""
    assert len(shapes) >= 2
    mats = choose_materials(np.random.default_rng(0), ["living room"])
    signatures = set()
    for shape in shapes:
        item = build(np.random.default_rng(1), mats, shape)
        bb = item.aabb()
        aspect = round(float((bb[5] - bb[2]) / max(bb[3] - bb[0], bb[4] - bb[1])), 1)
        signatures.add((len(item.parts), sum(len(p.faces) for p in item.parts), aspect))
    assert len(signatures) == len(shapes)


def test_houses_draw_their_own_goal_shapes(houses: dict[int, Scene]) -> None:
    draws = [HouseShapes.draw(np.random.default_rng(s)) for s in range(30)]
    for field in ("dining_chair", "couches", "toilet", "plants", "bed"):
        assert len({getattr(d, field) for d in draws}) >= 2, field
    meta = houses[SEEDS[0]].metadata["shapes"]
    assert set(meta) == set(GOAL_CATEGORIES)


def test_textures_change_pixels_but_not_depth_or_labels(houses: dict[int, Scene]) -> None:
    scene = houses[SEEDS[0]]
    assert {TEXTURE_ID[k] for k in ("wood", "paint", "fabric")} <= set(np.unique(scene.face_texture).tolist())
    cfg = SimConfig(width=80, height=60)
    grid = NavGrid.from_scene(scene)
    flat = Renderer.from_config(scene, SimConfig(width=80, height=60, textures=False, rgb_noise=0.0))
    textured = Renderer.from_config(scene, cfg)
    pose = best_view(textured, grid, np.random.default_rng(0), EYE)
    a = flat.render(*pose, EYE)
    b = textured.render(*pose, EYE)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.semantic, b.semantic)
    np.testing.assert_array_equal(a.instance, b.instance)
    assert not np.array_equal(a.rgb, b.rgb)
    # Within one instance flat shading has few distinct colours, texture has many.
    biggest = np.bincount(a.instance.ravel()).argmax()
    mask = a.instance == biggest
    assert len(np.unique(b.rgb[mask], axis=0)) > 2 * len(np.unique(a.rgb[mask], axis=0))


def test_textures_and_lighting_survive_the_glb_and_differ_per_house(houses: dict[int, Scene], tmp_path) -> None:
    scene = houses[SEEDS[0]]
    save_scene(scene, tmp_path / "h.glb")
    back = load_scene(tmp_path / "h.glb")
    np.testing.assert_array_equal(back.face_texture, scene.face_texture)
    assert Lighting.from_metadata(back.metadata) == Lighting.from_metadata(scene.metadata)
    lights = {Lighting.from_metadata(s.metadata) for s in houses.values()}
    assert len(lights) == len(houses) and Lighting() not in lights
    assert len(TEXTURES) == len(set(TEXTURES))


def test_generation_is_deterministic_with_textures(houses: dict[int, Scene]) -> None:
    again = generate_house(SEEDS[0])
    first = houses[SEEDS[0]]
    for name in ("vertices", "faces", "face_colors", "face_semantic", "face_instance", "face_texture"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    assert again.metadata == first.metadata
