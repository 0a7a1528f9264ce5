"""Renderer checks against numbers computed by hand from the geometry and the intrinsics."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from objnav.sim.categories import category_id
from objnav.embodiment import CAMERA_HEIGHT_M
from objnav.sim.config import SimConfig
from objnav.sim.render import (
    AMBIENT,
    BACKGROUND_RGB,
    DIFFUSE,
    LIGHT_DIRECTION,
    Frame,
    Renderer,
    camera_to_world,
)
from objnav.sim.scene import Scene, SceneBuilder
from objnav.types import CameraIntrinsics

HFOV = 79.0
EYE = 0.88  # camera height above the floor
SMALL = CameraIntrinsics.from_hfov(160, 120, HFOV)
LARGE = CameraIntrinsics.from_hfov(640, 480, HFOV)
GREY = (200, 200, 200)
TEXTURE_NOISE = 0.03  # the renderer's default rgb_noise
TEXTURE_GAIN_STEP = 0.025  # gains 0.55 .. 1.3 in 31 levels
NEAR_WALL_M = 1.0

_BOX_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float
)
_BOX_FACES = np.array(
    [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]
)


def add_box(builder: SceneBuilder, lo, hi, category: str, color=GREY) -> int:
    """An axis-aligned box (12 triangles) as one new instance; returns its instance id."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    iid = builder.new_instance(category)
    builder.add(lo + _BOX_CORNERS * (hi - lo), _BOX_FACES, color, iid)
    return iid


def add_quad(builder: SceneBuilder, center, normal, size: float, category: str, color=GREY) -> int:
    """A square of side ``size`` centred at ``center`` with the given normal."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.cross(n, helper)
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    c = np.asarray(center, float)
    h = size / 2
    verts = [c - h * a - h * b, c + h * a - h * b, c + h * a + h * b, c - h * a + h * b]
    iid = builder.new_instance(category)
    builder.add(verts, [[0, 1, 2], [0, 2, 3]], color, iid)
    return iid


def wall_scene(distance: float) -> Scene:
    """A wide wall whose near face is the plane x = distance (camera at the origin looks along +x)."""
    b = SceneBuilder("wall")
    add_box(b, (distance, -20, -5), (distance + 0.1, 20, 8), "wall")
    return b.build()


def pixel_of(point, intrinsics: CameraIntrinsics, position, yaw: float, tilt_deg: float = 0.0):
    """(row, col) of the pixel that sees a world point, projected by hand."""
    cam = camera_to_world(yaw, tilt_deg).T @ (np.asarray(point, float) - np.asarray(position, float))
    col = intrinsics.fx * cam[0] / cam[2] + intrinsics.cx
    row = intrinsics.fy * cam[1] / cam[2] + intrinsics.cy
    return int(math.floor(row)), int(math.floor(col))


def test_wall_depth_is_z_depth_not_ray_length():
    r = Renderer(wall_scene(2.0), SMALL, rgb_noise=0.0)
    f = r.render(0.0, 0.0, 0.0, EYE)
    assert f.depth[60, 80] == pytest.approx(2.0, abs=0.01)
    # An off-centre pixel: its ray is much longer than 2 m, its z-depth is still 2 m.
    row, col = 5, 8
    ray = SMALL.pixel_rays()[row, col]
    assert 2.0 * np.linalg.norm(ray) > 2.5
    assert f.depth[row, col] == pytest.approx(2.0, abs=0.01)
    np.testing.assert_allclose(f.depth, 2.0, atol=0.01)


def test_depth_clipped_to_range():
    far = Renderer(wall_scene(7.0), SMALL).render(0.0, 0.0, 0.0, EYE)
    near = Renderer(wall_scene(0.3), SMALL).render(0.0, 0.0, 0.0, EYE)
    assert np.all(far.depth == np.float32(5.0))
    assert np.all(near.depth == np.float32(0.5))
    # Beyond the far limit the wall is still labelled, as Habitat's semantic sensor does.
    assert np.all(far.semantic == category_id("wall"))


def test_backprojection_with_camera_to_world_lands_on_the_wall():
    r = Renderer(wall_scene(2.5), SMALL, rgb_noise=0.0)
    pos = np.array([0.4, -0.3, EYE])
    yaw, tilt = 0.3, 10.0
    f = r.render(pos[0], pos[1], yaw, EYE, tilt)
    pts = pos + (f.depth[..., None] * SMALL.pixel_rays()) @ camera_to_world(yaw, tilt).T
    np.testing.assert_allclose(pts[..., 0], 2.5, atol=0.01)


def test_object_pixel_has_its_semantic_and_instance_label():
    b = SceneBuilder("chair")
    add_box(b, (6, -20, -1), (6.1, 20, 5), "wall")
    chair = add_box(b, (2.8, 0.8, 0.3), (3.2, 1.2, 0.7), "chair")
    scene = b.build()
    pos = (0.0, 0.0, EYE)
    row, col = pixel_of((3.0, 1.0, 0.5), LARGE, pos, 0.0)
    assert 0 <= row < 480 and 0 <= col < 640
    assert col < 300 and row > 240  # left of and below the centre: +y is to the left
    f = Renderer(scene, LARGE).render(*pos[:2], 0.0, EYE)
    assert f.semantic[row, col] == category_id("chair")
    assert f.instance[row, col] == chair
    assert f.depth[row, col] == pytest.approx(2.8, abs=0.01)  # the chair's front face x = 2.8


def test_lambertian_ratio_head_on_vs_60_degrees():
    light = np.asarray(LIGHT_DIRECTION) / np.linalg.norm(LIGHT_DIRECTION)
    # The second face's normal is the light direction turned 60 degrees about a perpendicular axis.
    axis = np.cross(light, [0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    tilted = light * math.cos(math.radians(60)) + np.cross(axis, light) * math.sin(math.radians(60))
    assert float(tilted @ light) == pytest.approx(0.5)
    b = SceneBuilder("lambert")
    add_quad(b, (3.0, 0.8, EYE), light, 1.0, "wall")
    add_quad(b, (3.0, -0.8, EYE), -tilted, 1.0, "wall")  # flipped: shading is two-sided
    r = Renderer(b.build(), SMALL, rgb_noise=0.0)
    f = r.render(0.0, 0.0, 0.0, EYE)
    row, col_left = pixel_of((3.0, 0.8, EYE), SMALL, (0, 0, EYE), 0.0)
    _, col_right = pixel_of((3.0, -0.8, EYE), SMALL, (0, 0, EYE), 0.0)
    head_on = f.rgb[row, col_left].astype(float)
    oblique = f.rgb[row, col_right].astype(float)
    np.testing.assert_allclose(head_on, 200 * (AMBIENT + DIFFUSE * 1.0), atol=0.51)
    np.testing.assert_allclose(oblique, 200 * (AMBIENT + DIFFUSE * 0.5), atol=0.51)
    ratio = (AMBIENT + DIFFUSE * 0.5) / (AMBIENT + DIFFUSE)
    assert oblique[0] / head_on[0] == pytest.approx(ratio, abs=0.01)


def test_texture_noise_is_small_deterministic_and_seeded():
    scene = wall_scene(2.0)
    clean = Renderer(scene, SMALL, rgb_noise=0.0).render(0.0, 0.0, 0.0, EYE).rgb.astype(float)
    noisy_r = Renderer(scene, SMALL, rgb_noise=0.03)
    noisy = noisy_r.render(0.0, 0.0, 0.0, EYE).rgb.astype(float)
    assert np.all(np.abs(noisy - clean) <= 0.03 * clean + 0.51)
    assert noisy.std() > 0.5  # there is some texture
    again = noisy_r.render(0.0, 0.0, 0.0, EYE).rgb.astype(float)
    np.testing.assert_array_equal(noisy, again)
    other_seed = Renderer(scene, SMALL, rgb_noise=0.03, seed=1).render(0.0, 0.0, 0.0, EYE).rgb
    assert not np.array_equal(other_seed, noisy)
    # The noise level itself, not only its bound: a plain face's gain is 1 + 0.03 N(0, 1) (clipped
    # at +-1 sd), rounded to levels 0.025 apart with 1.0 a level, so a pixel reads brighter than
    # clean when the noise exceeds half a step, 0.0125 / 0.03 = 0.417 sd (darker likewise).
    near = wall_scene(NEAR_WALL_M)
    clean = Renderer(near, SMALL, rgb_noise=0.0).render(0.0, 0.0, 0.0, EYE).rgb.astype(float)
    noisy = Renderer(near, SMALL, rgb_noise=TEXTURE_NOISE).render(0.0, 0.0, 0.0, EYE).rgb.astype(float)
    assert float(clean.min()) * TEXTURE_GAIN_STEP > 1.0  # one level apart is a different uint8
    share = 0.5 * math.erfc(TEXTURE_GAIN_STEP / 2 / TEXTURE_NOISE / math.sqrt(2))  # normal tail
    assert share == pytest.approx(0.3385, abs=1e-4)
    # at 1 m a pixel spans 1.03 cm (> a 1 cm texel) and the view 1.64 x 1.23 m, under 2 x 1 periods
    # of the 1.28 m pattern: no texel is seen by more than 2 pixels, so n_eff >= pixels / 2
    n_eff = SMALL.width * SMALL.height / 2
    tol = 4 * math.sqrt(share * (1 - share) / n_eff)  # 4 standard errors: 0.019
    assert abs(float((noisy > clean).mean()) - share) <= tol
    assert abs(float((noisy < clean).mean()) - share) <= tol


def test_miss_is_void_zero_far_and_background():
    b = SceneBuilder("behind")
    add_box(b, (-3.0, -1, 0), (-2.9, 1, 2), "wall")  # behind the camera only
    f = Renderer(b.build(), SMALL).render(0.0, 0.0, 0.0, EYE)
    assert np.all(f.semantic == 0) and np.all(f.instance == 0)
    assert np.all(f.depth == np.float32(5.0))
    assert np.all(f.rgb == np.asarray(BACKGROUND_RGB, dtype=np.uint8))


@pytest.mark.parametrize("intrinsics", [SMALL, LARGE])
def test_shapes_and_dtypes(intrinsics):
    f = Renderer(wall_scene(2.0), intrinsics).render(0.0, 0.0, 0.0, EYE)
    h, w = intrinsics.height, intrinsics.width
    assert isinstance(f, Frame)
    assert f.rgb.shape == (h, w, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (h, w) and f.depth.dtype == np.float32
    assert f.semantic.shape == (h, w) and f.semantic.dtype == np.uint8
    assert f.instance.shape == (h, w) and f.instance.dtype == np.int32


def test_intrinsics_override_and_fresh_arrays():
    r = Renderer(wall_scene(2.0), SMALL)
    big = r.render(0.0, 0.0, 0.0, EYE, intrinsics=LARGE)
    small = r.render(0.0, 0.0, 0.0, EYE)
    assert big.depth.shape == (480, 640) and small.depth.shape == (120, 160)
    first = r.render(0.0, 0.0, 0.0, EYE)
    r.render(0.0, 0.0, 0.0, EYE, tilt_deg=80.0)  # must not overwrite ``first``
    np.testing.assert_allclose(first.depth, 2.0, atol=0.01)


def test_yaw_plus_90_degrees_looks_along_plus_y():
    b = SceneBuilder("yaw")
    plant = add_box(b, (-0.5, 3.0, 0.0), (0.5, 3.2, 2.0), "potted plant")
    r = Renderer(b.build(), SMALL)
    north = r.render(0.0, 0.0, math.pi / 2, EYE)
    east = r.render(0.0, 0.0, 0.0, EYE)
    assert north.instance[60, 80] == plant
    assert north.depth[60, 80] == pytest.approx(3.0, abs=0.01)
    assert np.all(east.instance == 0)


def floor_z_depth(row: int, col: int, tilt_deg: float, intrinsics: CameraIntrinsics) -> float:
    """z-depth of the floor at a pixel, from the pinhole model and a hand-built pitched camera.

    The camera pitches about its horizontal axis, so a pixel's column does not change it.
    """
    yn = (row + 0.5 - intrinsics.cy) / intrinsics.fy
    t = math.radians(tilt_deg)
    # Camera down axis has world z -cos(t), forward -sin(t); right is horizontal.
    dz = yn * -math.cos(t) - math.sin(t)
    return EYE / -dz


def test_tilt_down_sees_the_floor_closer():
    b = SceneBuilder("floor")
    add_box(b, (-30, -30, -0.1), (30, 30, 0.0), "floor")
    r = Renderer(b.build(), SMALL, depth_range=(0.0, 100.0))
    level = r.render(0.0, 0.0, 0.0, EYE)
    down = r.render(0.0, 0.0, 0.0, EYE, tilt_deg=30.0)
    for row, col in [(60, 80), (100, 20), (119, 159)]:
        assert down.depth[row, col] == pytest.approx(floor_z_depth(row, col, 30.0, SMALL), rel=1e-3)
        assert down.depth[row, col] < level.depth[row, col]
    assert level.depth[100, 20] == pytest.approx(floor_z_depth(100, 20, 0.0, SMALL), rel=1e-3)
    assert level.instance[0, 80] == 0  # looking level, the top half sees no floor
    assert down.depth[60, 80] == pytest.approx(EYE / math.sin(math.radians(30)), abs=0.02)


def test_tilted_view_of_a_wall_matches_a_hand_built_camera():
    """Tilt 30 deg down at a wall x = 3: z-depth is along the tilted optical axis, t = 3 / dir_x."""
    r = Renderer(wall_scene(3.0), SMALL, depth_range=(0.0, 100.0), rgb_noise=0.0)
    f = r.render(0.0, 0.0, 0.0, EYE, tilt_deg=30.0)
    t = math.radians(30.0)
    for row, col in [(60, 80), (0, 0), (119, 159), (30, 120)]:
        yn = (row + 0.5 - SMALL.cy) / SMALL.fy
        # forward = (cos t, 0, -sin t), down = (-sin t, 0, -cos t): the x component of the ray.
        dir_x = math.cos(t) - yn * math.sin(t)
        assert f.depth[row, col] == pytest.approx(3.0 / dir_x, abs=0.01)
    # Along an axis pitched down, lower points of a vertical wall lie further away.
    assert f.depth[119, 80] > f.depth[0, 80] + 1.0


def test_pickled_renderer_renders_identical_frames():
    b = SceneBuilder("pickle")
    add_box(b, (2.0, -3, 0), (2.1, 3, 2.5), "wall")
    add_box(b, (1.0, 0.2, 0), (1.4, 0.6, 0.9), "chair")
    r = Renderer(b.build(), SMALL, rgb_noise=0.03, seed=7)
    before = r.render(0.1, -0.2, 0.2, EYE, 5.0)  # builds the Embree scene first
    copy = pickle.loads(pickle.dumps(r))
    after = copy.render(0.1, -0.2, 0.2, EYE, 5.0)
    for name in ("rgb", "depth", "semantic", "instance"):
        np.testing.assert_array_equal(getattr(before, name), getattr(after, name))


def test_vertical_fov_at_4_3_from_a_pixel_angle():
    """A ceiling 1 m above the camera: the top row's depth gives its ray angle, hence the VFOV."""
    b = SceneBuilder("ceiling")
    add_box(b, (-30, -30, EYE + 1.0), (30, 30, EYE + 1.1), "ceiling")
    r = Renderer(b.build(), LARGE, depth_range=(0.0, 100.0))
    f = r.render(0.0, 0.0, 0.0, EYE)
    depth = float(f.depth[0, 320])
    half_rows = LARGE.height / 2
    # The top row's ray passes half a pixel inside the image edge.
    tan_edge = (1.0 / depth) * half_rows / (half_rows - 0.5)
    assert 2 * math.degrees(math.atan(tan_edge)) == pytest.approx(63.45, abs=0.02)


def test_from_config_and_bad_input():
    cfg = SimConfig(width=160, height=120, depth_max_m=4.0, rgb_noise=0.0)
    r = Renderer.from_config(wall_scene(4.5), cfg)
    assert r.intrinsics == SMALL
    f = r.render(0.0, 0.0, 0.0, CAMERA_HEIGHT_M)
    assert np.all(f.depth == np.float32(4.0))
    with pytest.raises(ValueError, match="depth_range"):
        Renderer(wall_scene(2.0), SMALL, depth_range=(3.0, 1.0))
    with pytest.raises(ValueError, match="rgb_noise"):
        Renderer(wall_scene(2.0), SMALL, rgb_noise=-0.1)


def test_world_rays_are_the_rays_render_casts():
    r = Renderer(wall_scene(2.0), SMALL, depth_range=(0.0, 100.0), rgb_noise=0.0)
    origins, directions = r.world_rays(0.2, 0.1, 0.25, EYE, 12.0)
    assert origins.shape == directions.shape == (160 * 120, 3)
    assert origins.flags["C_CONTIGUOUS"] and directions.flags["C_CONTIGUOUS"]
    np.testing.assert_allclose(origins, np.broadcast_to([0.2, 0.1, EYE], origins.shape), atol=1e-6)
    tfar = r.embree_scene.run(origins, directions, output=1)["tfar"]
    depth = r.render(0.2, 0.1, 0.25, EYE, 12.0).depth
    np.testing.assert_array_equal(tfar.reshape(120, 160), depth)
