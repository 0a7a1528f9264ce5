"""Success regions: within 1 m of the target geodesically, walls in the way count."""

import numpy as np

from objnav.sim.navgrid import NavGrid
from objnav.task.goals import GoalIndex
from scenes_helpers import make_room_scene


def _index(scene):
    return GoalIndex(scene, NavGrid.from_scene(scene))


def test_a_chair_behind_a_wall_is_not_within_reach() -> None:
    # A full-height wall along x = 2.0 (from y = 0 to 4.5, gap above y = 4.5) and a chair
    # right behind it at x in [2.1, 2.6]; the room is 4 x 6 m.
    scene = make_room_scene(inner_walls=[((1.95, 0.0), (2.05, 4.5))],
                            objects=[("chair", (2.1, 1.0, 0.0), (2.6, 1.5, 0.9))])
    region = _index(scene).region("chair")
    grid = region.grid
    near_same_side = grid.world_to_cell(np.array([3.0, 1.25]))
    across_wall = grid.world_to_cell(np.array([1.6, 1.25]))  # 0.5 m from the chair, wall between
    assert region.region[tuple(near_same_side)]
    assert not region.region[tuple(across_wall)]
    # Going round the wall's end is far more than 1 m: the distance field says so too.
    assert region.distance(1.6, 1.25) > 5.0


def test_a_tv_standing_on_a_cabinet_is_reachable_from_in_front() -> None:
    # A 0.6 m deep cabinet against the wall at y = 6 with a thin tv on top at its back.
    scene = make_room_scene(objects=[("cabinet", (1.5, 5.4, 0.0), (2.5, 6.0, 0.6)),
                                     ("tv", (1.7, 5.9, 0.6), (2.3, 5.97, 1.2))])
    region = _index(scene).region("tv")
    assert region is not None and region.reachable
    in_front = region.grid.world_to_cell(np.array([2.0, 5.0]))  # 0.9 m from the tv, over the cabinet
    assert region.region[tuple(in_front)]
    far = region.grid.world_to_cell(np.array([2.0, 4.5]))  # 1.4 m away
    assert not region.region[tuple(far)]
