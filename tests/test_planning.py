"""The Fast Marching local policy against hand-computed numbers and a simulated point robot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from objnav.planning import (
    CollisionMap,
    FMMPlanner,
    PlannerConfig,
    dilate,
    dilation_radius_cells,
    disk,
    distance_field,
)
from objnav.types import Action
from planning_helpers import CELL, STEP, TURN, PointRobot, cluttered_map, drive, geodesic_cells, wall_world


# ----------------------------------------------------------------------------- dilation
def test_dilation_radius_and_disk_by_hand() -> None:
    assert dilation_radius_cells(0.18, 0.05) == 4  # 3.6 cells, rounded up
    assert dilation_radius_cells(0.20, 0.05) == 4  # exactly 4, not 5
    assert dilation_radius_cells(0.10, 0.05) == 2
    # Offsets with dy^2 + dx^2 <= 16, row by row: 1 + 5 + 7 + 7 + 9 + 7 + 7 + 5 + 1.
    assert disk(4).sum() == 49
    one = np.zeros((21, 21), dtype=bool)
    one[10, 10] = True
    grown = dilate(one, 4)
    assert grown[10, 6] and grown[10, 14] and grown[13, 12] and not grown[13, 13] and not grown[10, 5]
    rng = np.random.default_rng(0)
    for radius in (1, 2, 3, 4, 6):
        mask = rng.random((50, 70)) < 0.03
        assert np.array_equal(dilate(mask, radius), ndimage.binary_dilation(mask, structure=disk(radius)))
    for shape in ((1, 1), (2, 5), (3, 1), (7, 2)):  # arrays thinner than the disk
        mask = rng.random(shape) < 0.5
        assert np.array_equal(dilate(mask, 4), ndimage.binary_dilation(mask, structure=disk(4)))


# ----------------------------------------------------------------------------- fields
def test_distance_field_free_space_and_around_wall() -> None:
    free = np.ones((60, 60), dtype=bool)
    goal = np.zeros_like(free)
    goal[20, 20] = True
    d = distance_field(free, goal, CELL)
    assert d[20, 20] == 0.0
    assert d[20, 40] == pytest.approx(1.0, abs=1e-6)  # 20 cells along a row
    assert d[35, 40] == pytest.approx(math.hypot(15, 20) * CELL, rel=0.02)
    free[:41, 30] = False  # wall, rows 0..40 at column 30
    d = distance_field(free, goal, CELL)
    # Around the wall's end: (20,20) -> (41,30) -> (20,40), two legs of sqrt(21^2 + 10^2) cells.
    around = 2 * math.hypot(21, 10) * CELL
    assert d[20, 40] == pytest.approx(around, rel=0.03)
    assert math.isinf(d[10, 30])  # a wall cell
    closed = free.copy()
    closed[45:56, 45] = closed[45:56, 55] = closed[45, 45:56] = closed[55, 45:56] = False
    d = distance_field(closed, goal, CELL)
    assert math.isinf(d[50, 50]) and math.isfinite(d[58, 58])
    assert np.all(np.isinf(distance_field(free, np.zeros_like(goal), CELL)))


# ----------------------------------------------------------------------------- collisions
def make_collision_map(shape=(40, 40)) -> CollisionMap:
    return CollisionMap(shape, CELL, offset_m=0.18, depth_m=0.15, width_m=0.36, min_fraction=0.2)


def test_blocked_move_marks_hand_computed_cells_heading_0_and_90() -> None:
    # Agent at the centre of cell (20, 20). Ahead distance of cell k cells away: 0.05 k;
    # [0.18, 0.33] m -> k in {4, 5, 6}; lateral |0.05 j| <= 0.18 -> j in -3..3.
    cmap = make_collision_map()
    agent = np.array([20.5, 20.5])
    assert not cmap.update(agent, agent + [0.0, 4.0], 0.0, Action.MOVE_FORWARD, STEP)  # 0.2 m: not blocked
    assert not cmap.update(agent, agent, 0.0, Action.TURN_LEFT, STEP)  # turns never collide
    assert not cmap.mask.any()
    assert cmap.update(agent, agent, 0.0, Action.MOVE_FORWARD, STEP)
    expected = np.zeros((40, 40), dtype=bool)
    expected[17:24, 24:27] = True
    assert np.array_equal(cmap.mask, expected)
    cmap.clear()
    assert cmap.update(agent, agent, math.pi / 2, Action.MOVE_FORWARD, STEP)  # facing +y = +row
    expected = np.zeros((40, 40), dtype=bool)
    expected[24:27, 17:24] = True
    assert np.array_equal(cmap.mask, expected)
    cmap.clear()  # moved 0.6 cells = 3 cm < 20% of 25 cm: blocked, marked from where it stands
    assert cmap.update(agent, agent + [0.0, 0.6], 0.0, Action.MOVE_FORWARD, STEP)
    expected = np.zeros((40, 40), dtype=bool)
    expected[17:24, 25:28] = True  # (c + 0.5 - 21.1) * 0.05 in [0.18, 0.33] -> c in 25..27
    assert np.array_equal(cmap.mask, expected)


def test_planner_records_collision_only_after_a_blocked_forward() -> None:
    planner = FMMPlanner(PlannerConfig())
    obstacle = np.zeros((80, 80), dtype=bool)
    goal = np.zeros_like(obstacle)
    goal[40, 75] = True
    first = planner.plan(obstacle, goal, (40.5, 40.5), 0.0, False)
    assert first.action == Action.MOVE_FORWARD and not first.collision
    moved = planner.plan(obstacle, goal, (40.5, 45.5), 0.0, False)  # the step succeeded
    assert not moved.collision and not planner.collisions.mask.any()
    blocked = planner.plan(obstacle, goal, (40.5, 45.5), 0.0, False)  # it did not move
    assert blocked.collision
    expected = np.zeros_like(obstacle)
    expected[37:44, 49:52] = True
    assert np.array_equal(planner.collisions.mask, expected)
    assert blocked.action != Action.MOVE_FORWARD  # the way ahead is now blocked
    turned = planner.plan(obstacle, goal, (40.5, 45.5), 0.0, False, last_action=Action.TURN_LEFT)
    assert not turned.collision


# ----------------------------------------------------------------------------- driving
KNOWN_MAP_MAX_STEPS = 43  # the wall world's known-map bound (test_point_robot_on_a_known_map_...)
FULL_TURN_STEPS = 12  # 360 deg in 30 deg turns
@pytest.mark.parametrize("steering", ["angle", "lookahead"])
def test_point_robot_reaches_target_behind_wall_and_stops_within_1m(steering: str) -> None:
    occ, target = wall_world()
    robot = PointRobot(occ, (30.5, 20.5), 0.0)
    planner = FMMPlanner(PlannerConfig(steering=steering))
    known = np.zeros_like(occ)
    results = drive(planner, robot, known, target, 300, reveal=occ)
    assert results[-1].action == Action.STOP and results[-1].reason == "target_reached"
    geo = geodesic_cells(~occ | target, target)
    r, c = np.floor(robot.rc).astype(int)
    assert geo[r, c] * CELL <= 1.0
    assert robot.rc[1] > 60  # it went round the wall: the target is on the other side
    # The known-map bound of the next test (43 steps) plus one full turn (12 turns of 30 deg)
    # for re-planning when the wall comes into view (33-35 steps measured).
    assert len(results) <= KNOWN_MAP_MAX_STEPS + FULL_TURN_STEPS
    assert planner.stats["reused"] > 0  # turning in place re-used fields


# Success is judged within 1 m; the planner STOPs 0.1 m (stop_margin_m) inside that.
STOP_M = 0.9
PATH_SLACK = 1.25  # forward travel allowed over the geodesic still to go
# Turns of the hand path from heading 0: to the wall's end, (30.5, 20.5) -> (84, 60.5), is
# atan2(53.5, 40) = 53 deg, 2 turns left (60 deg); from there to the target, (84, 60.5) ->
# (31.5, 96.5), atan2(-52.5, 36) = -56 deg, 4 turns right (-60 deg).
HAND_TURNS = 6
BAND_CELLS = 4  # the agent's 0.18 m radius in 5 cm cells, rounded up: where it may stand by the target


@pytest.mark.parametrize("steering", ["angle", "lookahead"])
def test_point_robot_on_a_known_map_drives_near_the_geodesic(steering: str) -> None:
    """With nothing to discover, the forward moves are the path length: a detour, a loop or
    dithering shows as moves beyond the geodesic that no unseen wall can excuse."""
    occ, target = wall_world()
    robot = PointRobot(occ, (30.5, 20.5), 0.0)
    planner = FMMPlanner(PlannerConfig(steering=steering))
    results = drive(planner, robot, occ.copy(), target, 300)  # the whole map known from the first step
    assert results[-1].action == Action.STOP and results[-1].reason == "target_reached"
    assert robot.collisions == 0  # the known walls, dilated, are what the robot cannot enter
    # Reference: Dijkstra (tests' own) over the robot's navigable cells (scipy clearance, not
    # the planner's dilation) plus the cells within 4 cells of the target, where it may finish.
    band = ndimage.distance_transform_edt(~target) <= BAND_CELLS
    geo = geodesic_cells(robot.navigable | band, target)
    start_m = geo[30, 20] * CELL
    # The two straight legs of the hand path, to the target's centre: 6.52 m; the reference ends
    # at the band (0.2 m, plus a diagonal's rounding, sooner) and its 8-connected steps add up to 8%.
    hand_m = (math.hypot(53.5, 40.0) + math.hypot(52.5, 36.0)) * CELL
    assert hand_m - 0.25 < start_m < 1.08 * hand_m, (start_m, hand_m)
    to_go_m = start_m - STOP_M  # no stop point is nearer the start than this (triangle inequality)
    forwards = sum(r.action == Action.MOVE_FORWARD for r in results)
    assert forwards * STEP <= PATH_SLACK * to_go_m, (forwards, to_go_m)  # 30 moves at most (7.5 m)
    # Forward moves within the slack, twice the hand path's turns (the angle rule zigzags) and the STOP.
    bound = math.floor(PATH_SLACK * to_go_m / STEP) + 2 * HAND_TURNS + 1
    assert bound == KNOWN_MAP_MAX_STEPS and len(results) <= bound
    r, c = np.floor(robot.rc).astype(int)
    assert geo[r, c] * CELL <= 1.0


@pytest.mark.parametrize("steering", ["angle", "lookahead"])
def test_point_robot_bumps_into_unmapped_obstacle_and_goes_round(steering: str) -> None:
    occ = np.zeros((100, 100), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    hidden = np.zeros_like(occ)
    hidden[40:61, 45:49] = True  # never in the map: too low for the camera, say
    target = np.zeros_like(occ)
    target[50, 90] = True
    robot = PointRobot(occ | hidden, (50.5, 10.5), 0.0)
    planner = FMMPlanner(PlannerConfig(steering=steering))
    results = drive(planner, robot, occ | target, target, 200)
    assert robot.collisions >= 1 and any(r.collision for r in results)
    assert results[-1].action == Action.STOP
    assert math.hypot(*(robot.rc - [50.5, 90.5])) * CELL <= 1.0


def forward_line_is_clear(planner: FMMPlanner, obstacle: np.ndarray, rc: np.ndarray, heading: float) -> bool:
    dilated = dilate(obstacle, planner.radius)
    ends = rc + STEP / CELL * np.linspace(0, 1, 12)[:, None] * np.array([math.sin(heading), math.cos(heading)])
    cells = np.floor(ends).astype(int)
    return not dilated[cells[:, 0], cells[:, 1]].any()


def test_lookahead_moves_only_along_clear_lines_where_the_angle_rule_does_not() -> None:
    clipped = {"angle": 0, "lookahead": 0}
    forwards = {"angle": 0, "lookahead": 0}
    for seed in range(4):
        obstacle = cluttered_map(seed, size=160)
        rng = np.random.default_rng(seed)
        goal = np.zeros_like(obstacle)
        goal[tuple(rng.integers(30, 130, 2))] = True
        clearance = ndimage.distance_transform_edt(~obstacle)
        near_walls = np.argwhere((clearance > 5) & (clearance < 7))  # just outside the dilation
        planners = {s: FMMPlanner(PlannerConfig(steering=s, use_window=False)) for s in clipped}  # one field each
        for index in rng.choice(len(near_walls), 60, replace=False):
            rc = near_walls[index] + rng.uniform(0.2, 0.8, 2)
            heading = float(rng.integers(0, 12)) * TURN
            for steering, planner in planners.items():
                result = planner.plan(obstacle, goal, rc, heading, False, last_action=Action.TURN_LEFT)
                if result.action == Action.MOVE_FORWARD:
                    forwards[steering] += 1
                    clipped[steering] += not forward_line_is_clear(planner, obstacle, rc, heading)
    assert clipped["lookahead"] == 0 and forwards["lookahead"] > 20, (clipped, forwards)
    assert clipped["angle"] > 0, (clipped, forwards)  # the check can fail: SemExp's rule cuts corners


# ----------------------------------------------------------------------------- fallbacks
def enclosed_goal_map(size: int = 80) -> tuple[np.ndarray, np.ndarray]:
    obstacle = np.zeros((size, size), dtype=bool)
    obstacle[50:71, 50] = obstacle[50:71, 70] = obstacle[50, 50:71] = obstacle[70, 50:71] = True
    goal = np.zeros_like(obstacle)
    goal[60, 60] = True
    return obstacle, goal


def test_unreachable_goal_runs_fallbacks_in_order_then_frontier_then_stop() -> None:
    obstacle, goal = enclosed_goal_map()
    planner = FMMPlanner(PlannerConfig(use_window=False))
    planner.plan(obstacle, goal, (20.5, 20.5), 0.0, True)
    planner.collisions.mark_ahead(np.array([20.5, 20.5]), 0.0)
    explored = np.zeros_like(obstacle)
    explored[:40, :40] = True
    result = planner.plan(obstacle, goal, (20.5, 20.5), 0.0, True, explored=explored, last_action=Action.TURN_LEFT)
    assert result.attempt_labels == ("goal", "clear_collisions", "dilation_3", "dilation_2", "dilation_1", "frontier")
    assert result.reason == "frontier" and not result.reachable and math.isinf(result.distance_to_goal_m)
    assert result.action != Action.STOP
    assert planner.collisions.mask.any()  # clearing did not open the way: the evidence is kept
    stg_r, stg_c = result.short_term_goal_rc
    assert max(stg_r, stg_c) > 20  # towards the frontier at row/col 39
    # The frontier by hand: explored cells next to unexplored ones, row 39 and column 39 of the
    # 40 x 40 explored square (the map's edge counts as explored; no obstacle there).
    frontier = [(39, c) for c in range(40)] + [(r, 39) for r in range(40)]

    def to_frontier(rc: tuple[float, float]) -> float:
        return min(math.hypot(rc[0] - (r + 0.5), rc[1] - (c + 0.5)) for r, c in frontier)

    agent_gap = to_frontier((20.5, 20.5))
    assert agent_gap == pytest.approx(19.0)  # 39.5 - 20.5, straight down (or right)
    # Within one 5-cell step the frontier is at best 5 cells nearer: (25, 20), straight down,
    # since (20, 25), to the right, is one of the collision cells (rows 17..23, columns 24..26).
    assert to_frontier((stg_r + 0.5, stg_c + 0.5)) == pytest.approx(agent_gap - STEP / CELL)
    everything = np.ones_like(obstacle)
    result = planner.plan(obstacle, goal, (20.5, 20.5), 0.0, True, explored=everything, last_action=Action.TURN_LEFT)
    assert result.attempt_labels[-3:] == ("frontier", "frontier_dilation_1", "nothing_left")
    assert result.action == Action.STOP and result.reason == "nothing_left"


def test_collisions_all_round_are_cleared_when_that_opens_the_way() -> None:
    obstacle = np.zeros((80, 80), dtype=bool)
    goal = np.zeros_like(obstacle)
    goal[40, 75] = True
    planner = FMMPlanner(PlannerConfig())
    planner.plan(obstacle, goal, (40.5, 40.5), 0.0, False)
    for k in range(8):  # bumped in every direction: walled in by its own collision cells
        planner.collisions.mark_ahead(np.array([40.5, 40.5]), k * math.pi / 4)
    result = planner.plan(obstacle, goal, (40.5, 40.5), 0.0, False, last_action=Action.TURN_LEFT)
    assert result.attempt_labels == ("goal", "clear_collisions") and result.reason == "clear_collisions"
    assert result.reachable and result.action == Action.MOVE_FORWARD and not planner.collisions.mask.any()


def test_window_planner_retries_full_map_before_fallbacks() -> None:
    obstacle, goal = enclosed_goal_map()
    planner = FMMPlanner(PlannerConfig(window_margin_m=0.5))
    result = planner.plan(obstacle, goal, (20.5, 20.5), 0.0, True)
    assert result.attempt_labels[:2] == ("goal", "full_map") and result.reason == "nothing_left"


def test_narrow_door_needs_a_smaller_dilation() -> None:
    obstacle = np.zeros((60, 60), dtype=bool)
    obstacle[:, 30] = True
    obstacle[25:32, 30] = False  # 7 free cells: closed at radius 4 (needs > 8), open at 3
    goal = np.zeros_like(obstacle)
    goal[28, 50] = True
    result = FMMPlanner(PlannerConfig()).plan(obstacle, goal, (28.5, 10.5), 0.0, False)
    assert result.attempt_labels[-1] == "dilation_3" and result.reachable and result.action == Action.MOVE_FORWARD


def test_agent_inside_dilated_obstacle_still_plans_away_from_wall() -> None:
    obstacle = np.zeros((60, 60), dtype=bool)
    obstacle[:, 30] = True
    goal = np.zeros_like(obstacle)
    goal[30, 5] = True
    # Two cells from the wall (inside its 4-cell dilation), facing away from it, goal ahead.
    result = FMMPlanner(PlannerConfig()).plan(obstacle, goal, (30.5, 28.5), math.pi, False)
    assert result.reason == "goal" and result.reachable and result.action == Action.MOVE_FORWARD
    assert result.distance_to_goal_m == pytest.approx((28.5 - 5.5) * CELL, abs=0.05)


def test_spurious_obstacle_where_the_agent_stands_does_not_end_the_episode() -> None:
    obstacle = np.zeros((60, 60), dtype=bool)
    obstacle[29:32, 19:22] = True  # mapped under the agent: its body is there, so it is noise
    goal = np.zeros_like(obstacle)
    goal[30, 50] = True
    result = FMMPlanner(PlannerConfig()).plan(obstacle, goal, (30.5, 20.5), 0.0, False)
    assert result.reachable and result.action == Action.MOVE_FORWARD


def test_hopeless_fallbacks_are_ruled_out_without_marching_the_map() -> None:
    obstacle = np.zeros((200, 200), dtype=bool)
    obstacle[92:109, 92] = obstacle[92:109, 108] = obstacle[92, 92:109] = obstacle[108, 92:109] = True
    goal = np.zeros_like(obstacle)
    goal[150, 150] = True
    explored = np.zeros_like(obstacle)
    explored[70:131, 70:131] = True  # its frontier lies outside the walls too
    planner = FMMPlanner(PlannerConfig())
    result = planner.plan(obstacle, goal, (100.5, 100.5), 0.0, True, explored=explored)
    assert result.reason == "nothing_left" and result.action == Action.STOP
    assert result.attempt_labels == (
        "goal", "full_map", "dilation_3", "dilation_2", "dilation_1", "frontier", "frontier_dilation_1", "nothing_left"
    )
    # Only the first, windowed field was marched; every later stage was ruled out by labelling.
    assert result.fmm_runs == 1 and planner.stats["prechecked_unreachable"] == 6
    # The verdicts are kept like fields: the next step (map unchanged) re-does none of it.
    again = planner.plan(obstacle, goal, (100.5, 100.5), 0.0, True, explored=explored, last_action=Action.TURN_LEFT)
    assert again.reason == "nothing_left" and again.fmm_runs == 0 and planner.stats["prechecked_unreachable"] == 6


def test_detour_found_on_the_whole_map_is_replanned_on_a_window_round_it() -> None:
    obstacle = np.zeros((240, 240), dtype=bool)
    obstacle[40:200, 120] = True  # a long wall between agent and goal; the way round is at row 200+
    goal = np.zeros_like(obstacle)
    goal[120, 140] = True
    planner = FMMPlanner(PlannerConfig(window_margin_m=1.0))
    first = planner.plan(obstacle, goal, (120.5, 100.5), 0.0, False)
    assert first.attempt_labels == ("goal", "full_map") and first.window == (0, 240, 0, 240)
    blocked = obstacle.copy()
    blocked[150:160, 100:110] = True  # on the detour's way: forces a recompute
    later = planner.plan(blocked, goal, (120.5, 100.5), 0.0, False, last_action=Action.TURN_LEFT)
    assert later.fmm_runs == 1 and later.reason == "goal"
    r0, r1, c0, c1 = later.window
    assert (r1 - r0) * (c1 - c0) < 240 * 240 and r1 >= 204  # round the wall's end, not the whole map
    fresh = FMMPlanner(PlannerConfig(use_window=False)).plan(blocked, goal, (120.5, 100.5), 0.0, False)
    assert later.distance_to_goal_m == pytest.approx(fresh.distance_to_goal_m, abs=0.05)


# ----------------------------------------------------------------------------- stop rule
def test_stop_is_geodesic_by_default_euclidean_on_request() -> None:
    obstacle = np.zeros((80, 80), dtype=bool)
    obstacle[:60, 40] = True  # a wall between agent and target, open at the bottom
    target = np.zeros_like(obstacle)
    target[20, 48] = True
    agent = (20.5, 32.5)  # 0.8 m away in a straight line, about 4 m round the wall
    geodesic = FMMPlanner(PlannerConfig()).plan(obstacle, target, agent, 0.0, True)
    assert geodesic.action != Action.STOP and geodesic.distance_to_goal_m > 3.5
    euclid = FMMPlanner(PlannerConfig(stop_metric="euclidean")).plan(obstacle, target, agent, 0.0, True)
    assert euclid.action == Action.STOP and euclid.reason == "target_reached"
    open_map = np.zeros_like(obstacle)
    near = FMMPlanner(PlannerConfig()).plan(open_map, target, (20.5, 31.5), 0.0, True)  # 0.85 m
    assert near.action == Action.STOP
    far = FMMPlanner(PlannerConfig()).plan(open_map, target, (20.5, 29.5), 0.0, True)  # 0.95 m > 0.9
    assert far.action == Action.MOVE_FORWARD
    not_target = FMMPlanner(PlannerConfig()).plan(open_map, target, (20.5, 31.5), 0.0, False)
    assert not_target.action == Action.MOVE_FORWARD and not not_target.goal_reached
