"""The semantic mapper against hand-computed cells (5 cm cells, start at cell (240, 240)).

A start-frame point (x, y) lies in cell (row, col) = (floor(y / 0.05 + 240), floor(x / 0.05 + 240)).
"""

import math

import numpy as np
import pytest
import torch

from objnav.mapping import (
    EXPLORED,
    FIRST_CATEGORY,
    OBSTACLE,
    MappingConfig,
    SemanticMapper,
    policy_channels,
    policy_input,
)
from objnav.perception import GroundTruthSegmenter
from objnav.sim.categories import category_id
from objnav.types import CameraIntrinsics, CameraPose, Observations

FAR = 5.0
HAND_CELLS = 480  # the hand-computed cells below use a 480-cell map, not the default size


def hand_cfg(**kw) -> MappingConfig:
    return MappingConfig(global_cells=HAND_CELLS, **kw)


RANGE = (0.5, FAR)
SMALL = CameraIntrinsics.from_hfov(3, 3, 90.0)  # f = 1.5; centre pixel ray (0, 0, 1)
WIDE = CameraIntrinsics.from_hfov(160, 120, 79.0)
LOW_CAMERA = CameraPose(height_m=0.5)  # a level ray then hits at 0.5 m: inside the obstacle band


def _one_pixel(depth_m: float, v: int = 1, u: int = 2) -> np.ndarray:
    depth = np.full((1, 3, 3), FAR, np.float32)
    depth[0, v, u] = depth_m
    return depth


def _update(mapper, state, depth, pose, intr=SMALL, camera=LOW_CAMERA, masks=None, **kw):
    return mapper.update(state, depth, masks, np.asarray(pose, np.float32).reshape(-1, 3), intr, camera, RANGE, **kw)


def _cells(channel: torch.Tensor) -> set[tuple[int, int]]:
    return {tuple(rc) for rc in torch.nonzero(channel).tolist()}


@pytest.mark.parametrize(
    "pose, depth, u, cell",
    [
        ((0.01, 0.01, 0.0), 2.0, 1, (240, 280)),  # (2.01, 0.01)
        ((0.01, 0.01, math.pi / 2), 2.0, 1, (280, 240)),  # facing +y: (0.01, 2.01)
        ((1.01, -0.49, math.pi), 1.5, 1, (230, 230)),  # facing -x: (-0.49, -0.49)
        ((-0.31, 0.72, -math.pi / 4), 2.0, 1, (226, 262)),  # (1.10421, -0.69421)
        ((0.01, 0.01, 0.0), 1.5, 2, (220, 270)),  # right pixel, ray x = 2/3: (1.51, -0.99)
        ((0.01, 0.01, math.pi / 2), 1.5, 2, (270, 260)),  # right of +y is +x: (1.01, 1.51)
    ],
)
def test_single_pixel_lands_in_hand_computed_cell(pose, depth, u, cell) -> None:
    mapper = SemanticMapper(hand_cfg())
    state = _update(mapper, mapper.new_state(1), _one_pixel(depth, v=1, u=u), pose)
    assert _cells(state.maps[0, EXPLORED]) == {cell}
    assert _cells(state.maps[0, OBSTACLE]) == {cell}  # 0.5 m high: an obstacle
    assert float(state.maps[0, FIRST_CATEGORY:].sum()) == 0.0


# The body's obstacle band is floor + 0.1 m <= z <= 0.88 m (Embodiment: obstacle_min_height_m,
# agent_height_m), inclusive at both ends (SemanticMapper._band). Heights 2 cm either side of each
# edge: a band shifted or widened by more than that flips one of them.
BAND_PROBES = [(0.08, False), (0.12, True), (0.86, True), (0.92, False)]


@pytest.mark.parametrize("height, obstacle", BAND_PROBES)
def test_obstacle_band_edges_at_hand_chosen_heights(height: float, obstacle: bool) -> None:
    """A point exactly at camera height (a level ray) is an obstacle only inside the body's band."""
    # SMALL's centre row has ray y = 0 and the camera is level, so the point's z is the camera height
    assert SMALL.pixel_rays()[1, 1].tolist() == pytest.approx([0.0, 0.0, 1.0])
    mapper = SemanticMapper(hand_cfg())
    state = _update(mapper, mapper.new_state(1), _one_pixel(2.0, v=1, u=1), (0.01, 0.01, 0.0),
                    camera=CameraPose(height_m=height))
    cell = (240, 280)  # (2.01, 0.01)
    assert _cells(state.maps[0, EXPLORED]) == {cell}  # seen at every height: explored
    assert _cells(state.maps[0, OBSTACLE]) == ({cell} if obstacle else set())


def _wall_and_floor_depth(wall_x: float, intr: CameraIntrinsics, height: float) -> np.ndarray:
    """z-depth of a fronto-parallel wall ``wall_x`` ahead above a floor ``height`` below the camera."""
    ry = intr.pixel_rays()[..., 1]
    floor = np.where(ry > 0, height / np.maximum(ry, 1e-9), np.inf)
    return np.clip(np.minimum(floor, wall_x), *RANGE).astype(np.float32)[None]


def test_wall_two_metres_ahead_fills_one_line_of_obstacles() -> None:
    mapper = SemanticMapper(hand_cfg())
    wall_x = 2.025  # column floor(2.025 / 0.05 + 240) = 280
    depth = _wall_and_floor_depth(wall_x, WIDE, 0.88)
    state = _update(mapper, mapper.new_state(1), depth, (0.0, 0.0, 0.0), intr=WIDE, camera=CameraPose())
    # every image column sees the wall inside the band; its lateral offset is -ray_x * 2.025
    rx = WIDE.pixel_rays()[0, :, 0].astype(np.float64)
    rows = {int(math.floor(-r * wall_x / 0.05 + 240)) for r in rx}
    assert _cells(state.maps[0, OBSTACLE]) == {(r, 280) for r in rows}
    # floor from 0.88 / tan(31.7 deg) = 1.43 m to the wall: explored, not obstacle
    floor_cell = (240, math.floor(1.7 / 0.05 + 240))
    assert state.maps[0, EXPLORED][floor_cell] == 1 and state.maps[0, OBSTACLE][floor_cell] == 0
    assert state.maps[0, EXPLORED, 240, math.floor(1.3 / 0.05 + 240)] == 0  # below the view
    assert state.maps[0, EXPLORED, 240, 281] == 0  # behind the wall


def test_wall_mounted_tv_is_mapped_but_not_an_obstacle() -> None:
    # top-centre pixel: ray y = -2/3, so z-depth 0.93 is 0.88 + 0.62 = 1.50 m above the floor
    depth = _one_pixel(0.93, v=0, u=1)
    semantic = np.full((3, 3), category_id("wall"), np.uint8)
    semantic[0, 1] = category_id("tv")
    obs = Observations(rgb=np.zeros((3, 3, 3), np.uint8), depth=depth[0], pose=np.array([0.01, 0.01, 0.0]),
                       goal=5, intrinsics=SMALL, camera=CameraPose(), semantic=semantic, depth_range=RANGE)
    mapper = SemanticMapper(hand_cfg())
    state = mapper.update_from_observations(mapper.new_state(1), [obs], GroundTruthSegmenter())
    cell = (240, math.floor(0.94 / 0.05 + 240))  # x = 0.01 + 0.93
    assert float(state.maps[0, OBSTACLE].sum()) == 0.0
    assert _cells(state.maps[0, FIRST_CATEGORY + 5]) == {cell}
    assert float(state.maps[0, FIRST_CATEGORY : FIRST_CATEGORY + 5].sum()) == 0.0
    assert _cells(state.maps[0, EXPLORED]) == {cell}


def test_pixels_without_return_add_nothing() -> None:
    depth = np.full((1, 120, 160), FAR, np.float32)
    depth[0, :10] = np.inf
    depth[0, 10:20] = FAR - 1e-4  # within the far tolerance: still "no return"
    depth[0, 20:30] = 0.0  # invalid
    mapper = SemanticMapper(hand_cfg())
    masks = np.ones((1, 6, 120, 160), bool)
    state = _update(mapper, mapper.new_state(1), depth, (0, 0, 0), intr=WIDE, masks=masks)
    assert float(state.maps.sum()) == 0.0


def test_category_scores_keep_the_maximum_above_the_threshold() -> None:
    mapper = SemanticMapper(hand_cfg(category_min_score=0.5))
    state = mapper.new_state(1)
    for score in (0.7, 0.6, 0.4):  # the same pixel seen three times
        masks = np.zeros((1, 6, 3, 3), np.float32)
        masks[0, 2, 1, 2] = score
        _update(mapper, state, _one_pixel(2.0), (0.01, 0.01, 0), masks=masks)
    assert state.maps[0, FIRST_CATEGORY + 2, 213, 280] == pytest.approx(0.7)
    masks = np.zeros((1, 6, 3, 3), np.float32)
    masks[0, 3, 1, 2] = 0.4  # below the threshold: not mapped
    _update(mapper, state, _one_pixel(2.0), (0.01, 0.01, 0), masks=masks)
    assert float(state.maps[0, FIRST_CATEGORY + 3].sum()) == 0.0
    with pytest.raises(ValueError, match="masks must be"):
        _update(mapper, state, _one_pixel(2.0), (0.01, 0.01, 0), masks=np.zeros((1, 5, 3, 3), bool))


def test_nan_depth_is_an_error_naming_the_element_unless_dropped() -> None:
    depth = np.concatenate([_one_pixel(2.0), _one_pixel(2.0)])
    depth[1, 0, 0] = np.nan
    mapper = SemanticMapper(hand_cfg())
    with pytest.raises(ValueError, match="batch element 1"):
        _update(mapper, mapper.new_state(2), depth, [(0.01, 0.01, 0)] * 2)
    lenient = SemanticMapper(hand_cfg(drop_nan_depth=True))
    state = _update(lenient, lenient.new_state(2), depth, [(0.01, 0.01, 0)] * 2)
    assert _cells(state.maps[1, EXPLORED]) == {(213, 280)}  # (2.01, 0.01 - 4/3)


def _floor_depth(intr: CameraIntrinsics, camera: CameraPose) -> np.ndarray:
    """z-depth of a flat floor, from an explicit camera-to-agent rotation matrix."""
    t = math.radians(camera.tilt_deg)
    cam_to_level = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # x right, y down, z fwd
    tilt = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    up = (intr.pixel_rays().astype(float) @ (tilt @ cam_to_level).T)[..., 2]  # per metre of z-depth
    depth = np.where(up < 0, camera.height_m / np.maximum(-up, 1e-9), np.inf)
    return np.minimum(depth, FAR).astype(np.float32)[None]


def test_tilted_camera_maps_the_floor_without_obstacles_or_holes() -> None:
    camera = CameraPose(height_m=0.88, tilt_deg=30.0)
    mapper = SemanticMapper(hand_cfg())
    state = _update(mapper, mapper.new_state(1), _floor_depth(WIDE, camera), (0, 0.01, 0), intr=WIDE, camera=camera)
    assert float(state.maps[0, OBSTACLE].sum()) == 0.0
    explored = state.maps[0, EXPLORED]
    # the lowest ray looks 30 + 31.72 deg down: the floor starts 0.88 / tan(61.72 deg) = 0.474 m ahead
    nearest_col = int(torch.nonzero(explored)[:, 1].min())
    assert nearest_col == math.floor(0.88 / math.tan(math.radians(30 + WIDE.vfov_deg / 2)) / 0.05 + 240)
    # the optical axis meets the floor 0.88 / tan(30 deg) = 1.524 m ahead; no holes up to 4.5 m
    assert explored[240, math.floor(1.524 / 0.05 + 240)] == 1
    line = explored[239:241, nearest_col : math.floor(4.5 / 0.05 + 240)].amax(0)
    assert bool(line.all())


def test_batch_of_two_equals_two_single_updates() -> None:
    rng = np.random.default_rng(3)
    cams = [CameraPose(0.88, 0.0), CameraPose(0.7, 20.0)]
    poses = np.array([[0.3, -0.2, 0.4], [-1.0, 0.5, 2.5]], np.float32)
    depth = np.concatenate([_wall_and_floor_depth(2.5, WIDE, 0.88), _floor_depth(WIDE, cams[1])])
    depth[:, 30:50, 40:70] = rng.uniform(0.6, 4.0, (2, 20, 30))
    masks = rng.uniform(0, 1, (2, 6, 120, 160)).astype(np.float32)
    mapper = SemanticMapper(hand_cfg())
    both = mapper.update(mapper.new_state(2), depth, masks, poses, WIDE, cams, RANGE)
    for i in range(2):
        one = mapper.update(mapper.new_state(1), depth[i : i + 1], masks[i : i + 1], poses[i : i + 1], WIDE,
                            cams[i], RANGE)
        assert torch.equal(both.maps[i], one.maps[0]) and torch.equal(both.visited[i], one.visited[0])
    assert float(both.maps[:, OBSTACLE].sum()) > 0 and float(both.maps[:, FIRST_CATEGORY:].sum()) > 0


def test_reset_clears_one_element_and_active_freezes_one() -> None:
    mapper = SemanticMapper(hand_cfg())
    state = _update(mapper, mapper.new_state(2), np.concatenate([_one_pixel(2.0)] * 2), [(0.51, 0.01, 0)] * 2)
    kept = state.maps[1].clone()
    far = np.full((2, 3, 3), FAR, np.float32)
    _update(mapper, state, far, [(0.01, 0.01, 0), (1.01, 0.01, 0)], reset=[True, False], active=[True, False])
    assert float(state.maps[0].sum()) == 0.0 and _cells(state.visited[0]) == {(240, 240)}
    assert torch.equal(state.maps[1], kept)
    assert state.pose[1].tolist() == pytest.approx([0.51, 0.01, 0.0])  # inactive: pose unchanged


def test_trajectory_marks_every_cell_passed() -> None:
    mapper = SemanticMapper(hand_cfg())
    state = mapper.new_state(1)
    far = np.full((1, 3, 3), FAR, np.float32)
    for x in (0.01, 0.26):
        _update(mapper, state, far, (x, 0.01, 0))
    assert _cells(state.visited[0]) == {(240, c) for c in range(240, 246)}


def test_min_points_per_cell_ignores_a_stray_point() -> None:
    strict = SemanticMapper(hand_cfg(min_points_per_cell=2))
    state = _update(strict, strict.new_state(1), _one_pixel(2.0), (0.01, 0.01, 0))
    _update(strict, state, _one_pixel(2.0), (0.01, 0.01, 0))  # seen twice, but one point per frame
    assert float(state.maps[0, OBSTACLE].sum()) == 0.0 and float(state.maps[0, EXPLORED].sum()) == 1.0
    # a wall puts dozens of points in each of its cells: the same line as without the threshold
    depth = _wall_and_floor_depth(2.025, WIDE, 0.88)
    maps = [_update(m, m.new_state(1), depth, (0, 0, 0), intr=WIDE, camera=CameraPose()).maps
            for m in (strict, SemanticMapper(hand_cfg()))]
    assert torch.equal(maps[0][0, OBSTACLE], maps[1][0, OBSTACLE]) and float(maps[0][0, OBSTACLE].sum()) > 60


def test_recenter_puts_the_agent_at_the_window_centre() -> None:
    mapper = SemanticMapper(hand_cfg())
    state = _update(mapper, mapper.new_state(2), np.full((2, 3, 3), FAR, np.float32),
                    [(3.01, -1.99, 0.0), (11.9, 0.01, 0.0)])
    assert state.agent_cells().tolist() == [[200, 300], [240, 478]]
    assert state.agent_local_cells().tolist() == [[80, 180], [120, 358]]  # window still at (120, 120)
    assert state.near_window_edge(40).tolist() == [False, True]
    assert state.near_window_edge(90).tolist() == [True, True]
    state.recenter()
    assert state.local_origin.tolist() == [[80, 180], [120, 240]]  # the second is clamped to the map
    assert state.agent_local_cells().tolist() == [[120, 120], [120, 238]]
    state.maps[0, OBSTACLE, 200, 300] = 1
    assert state.local_maps()[0, OBSTACLE, 120, 120] == 1


def test_policy_input_shapes_and_channel_order() -> None:
    cfg = hand_cfg()
    mapper = SemanticMapper(cfg)
    state = _update(mapper, mapper.new_state(1), np.full((1, 3, 3), FAR, np.float32), (0.01, 0.01, 0))
    state.maps[0, OBSTACLE, 250, 260] = 1
    state.maps[0, EXPLORED, 200, 300] = 1
    state.maps[0, FIRST_CATEGORY + 2, 230, 250] = 1
    x = policy_input(state, 4, cfg)
    assert x.shape == (1, policy_channels(cfg), 240, 240) == (1, 14, 240, 240)
    expected = {
        0: {(130, 140)},  # local obstacle: window origin (120, 120)
        1: {(80, 180)},
        2: {(r, c) for r in range(119, 122) for c in range(119, 122)},  # agent at local (120, 120)
        3: {(120, 120)},
        4: {(125, 130)},  # global max-pooled by 2
        5: {(100, 150)},
        6: {(r, c) for r in range(119, 122) for c in range(119, 122)},  # global (240, 240) / 2
        7: {(120, 120)},
        10: {(110, 130)},  # category 2, table order
    }
    for channel in range(x.shape[1]):
        assert _cells(x[0, channel]) == expected.get(channel, set()), channel


def test_goal_channel_puts_the_target_first() -> None:
    base = hand_cfg()
    state = SemanticMapper(base).new_state(2)
    for c in range(6):
        state.maps[:, FIRST_CATEGORY + c, 200 + c, 250] = 1  # category c at local row 80 + c
    def rows(x, b):
        return [int(torch.nonzero(x[b, ch])[0, 0]) - 80 for ch in range(8, x.shape[1])]
    first = hand_cfg(goal_channel="first")
    x = policy_input(state, torch.tensor([3, 0]), first)
    assert x.shape[1] == policy_channels(first) == 14
    assert rows(x, 0) == [3, 0, 1, 2, 4, 5] and rows(x, 1) == [0, 1, 2, 3, 4, 5]
    extra = hand_cfg(goal_channel="extra")
    x = policy_input(state, [5, 1], extra)
    assert x.shape[1] == policy_channels(extra) == 15
    assert rows(x, 0) == [5, 0, 1, 2, 3, 4, 5] and rows(x, 1) == [1, 0, 1, 2, 3, 4, 5]
    assert rows(policy_input(state, 3, base), 0) == [0, 1, 2, 3, 4, 5]


def test_map_of_rendered_room_matches_the_plan_at_known_cells() -> None:
    from objnav.sim.render import Renderer
    from scenes_helpers import make_room_scene

    couch = ((2.6, 4.2, 0.0), (3.6, 5.2, 0.45))
    tv = ((3.7, 2.5, 1.1), (3.8, 3.5, 1.6))  # on an arm, in front of the east wall (x = 4)
    scene = make_room_scene(4.0, 6.0, objects=[("couch", *couch), ("tv", *tv)])
    renderer = Renderer(scene, WIDE, depth_range=RANGE, rgb_noise=0.0)
    start = np.array([1.025, 1.025])  # map cell edges then lie at world x = 1.025 + 0.05 k
    mapper, seg = SemanticMapper(hand_cfg()), GroundTruthSegmenter()
    state = mapper.new_state(1)
    for spot in (start, np.array([2.025, 3.025])):
        for k in range(12):
            yaw = k * math.radians(30)
            f = renderer.render(spot[0], spot[1], yaw, 0.88)
            obs = Observations(rgb=f.rgb, depth=f.depth, pose=np.array([*(spot - start), yaw]), goal=0,
                               intrinsics=WIDE, semantic=f.semantic, depth_range=RANGE)
            mapper.update_from_observations(state, [obs], seg)

    def cell(v: float, s: float) -> int:  # world coordinate -> map index
        return math.floor((v - s) / 0.05 + 240)

    maps = state.maps[0]
    rows = lambda lo, hi: slice(cell(lo, start[1]), cell(hi, start[1]) + 1)  # noqa: E731
    cols = lambda lo, hi: slice(cell(lo, start[0]), cell(hi, start[0]) + 1)  # noqa: E731
    couch_fp = (rows(couch[0][1], couch[1][1]), cols(couch[0][0], couch[1][0]))
    tv_fp = (rows(tv[0][1], tv[1][1]), cols(tv[0][0], tv[1][0]))
    couch_ch, tv_ch = FIRST_CATEGORY + 1, FIRST_CATEGORY + 5
    # every category cell lies in its object's footprint; the couch top is covered
    assert float(maps[couch_ch].sum()) == float(maps[couch_ch][couch_fp].sum()) > 0
    assert float((maps[couch_ch][couch_fp] * maps[OBSTACLE][couch_fp]).mean()) >= 0.9
    assert float(maps[tv_ch].sum()) == float(maps[tv_ch][tv_fp].sum())
    assert int(maps[tv_ch][tv_fp].amax(1).sum()) >= 15  # of its 21 rows
    assert float(maps[OBSTACLE][tv_fp].sum()) == 0.0  # 1.1 m up: the floor below is free
    # east wall face (x = 4.0, column 299) beside the tv; open floor in front of it
    wall_rows = rows(1.5, 2.4)
    assert bool(maps[OBSTACLE][wall_rows, cell(4.0, start[0])].all())
    assert float(maps[OBSTACLE][wall_rows, cols(1.5, 3.9)].sum()) == 0.0
    floor_cell = (cell(2.0, start[1]), cell(3.0, start[0]))
    assert maps[EXPLORED][floor_cell] == 1 and maps[OBSTACLE][floor_cell] == 0
    assert float(maps[EXPLORED][:, cell(4.15, start[0]) :].sum()) == 0.0  # nothing beyond the wall
