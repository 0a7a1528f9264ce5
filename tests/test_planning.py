"""The Fast Marching local policy against hand-computed numbers and a simulated point robot."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from scipy import ndimage

from objnav.config import ConfigError
from objnav.train.config import load_config
from objnav.planning import (
    CollisionMap,
    FMMPlanner,
    PlannerConfig,
    TargetTracker,
    choose_goal,
    dilate,
    dilation_radius_cells,
    disk,
    distance_field,
    frontier_mask,
)
from objnav.types import Action

CELL = 0.05
STEP = 0.25
TURN = math.radians(30.0)


# ----------------------------------------------------------------------------- helpers
def geodesic_cells(free: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """8-connected Dijkstra (steps 1 and sqrt 2) from ``sources`` over ``free``: an
    independent check that over-estimates true geodesics by at most 8%."""
    dist = np.full(free.shape, np.inf)
    heap = [(0.0, int(r), int(c)) for r, c in zip(*np.nonzero(sources))]
    for _, r, c in heap:
        dist[r, c] = 0.0
    heapq.heapify(heap)
    moves = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        d, r, c = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc, w in moves:
            nr, nc = r + dr, c + dc
            if 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc] and d + w < dist[nr, nc]:
                dist[nr, nc] = d + w
                heapq.heappush(heap, (d + w, nr, nc))
    return dist


class PointRobot:
    """0.25 m forward / 30 deg turns on a true occupancy grid; a blocked move stays put.

    Navigable: cell centres farther than the agent radius from every obstacle cell's
    centre, less half a cell (the obstacle's extent). A forward move is blocked when any
    point along it lands in a non-navigable cell.
    """

    def __init__(self, occupancy: np.ndarray, rc: tuple[float, float], heading: float, radius_m: float = 0.18):
        clearance = ndimage.distance_transform_edt(~occupancy) * CELL
        self.navigable = clearance > radius_m + CELL / 2
        self.rc = np.array(rc, dtype=float)
        self.heading = heading
        self.collisions = 0

    def act(self, action: Action) -> None:
        if action == Action.TURN_LEFT:
            self.heading += TURN
        elif action == Action.TURN_RIGHT:
            self.heading -= TURN
        elif action == Action.MOVE_FORWARD:
            step = STEP / CELL * np.array([math.sin(self.heading), math.cos(self.heading)])
            for t in np.linspace(0.1, 1.0, 10):
                r, c = np.floor(self.rc + t * step).astype(int)
                if not self.navigable[r, c]:
                    self.collisions += 1
                    return
            self.rc = self.rc + step


def drive(planner: FMMPlanner, robot: PointRobot, known: np.ndarray, goal: np.ndarray, steps: int,
          reveal: np.ndarray | None = None, reveal_m: float = 2.5) -> list:
    """Run the planner on the robot; ``reveal`` (true obstacles) is mapped within reveal_m."""
    results = []
    rows, cols = np.mgrid[: known.shape[0], : known.shape[1]]
    for _ in range(steps):
        if reveal is not None:
            near = np.hypot(rows + 0.5 - robot.rc[0], cols + 0.5 - robot.rc[1]) * CELL <= reveal_m
            known |= reveal & near
        result = planner.plan(known, goal, robot.rc, robot.heading, stop_when_reached=True)
        results.append(result)
        if result.action == Action.STOP:
            break
        robot.act(result.action)
    return results


def wall_world(size: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """A 6 m room, a wall across 4 m of it, a 3x3-cell target behind the wall."""
    occ = np.zeros((size, size), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:80, 60] = True  # wall from the top edge down to row 79, at x = 3 m
    target = np.zeros_like(occ)
    target[30:33, 95:98] = True
    occ |= target
    return occ, target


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
    assert len(results) < 150
    assert planner.stats["reused"] > 0  # turning in place re-used fields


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


# ----------------------------------------------------------------------------- window, reuse
def cluttered_map(seed: int, size: int = 200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((size, size), dtype=bool)
    for _ in range(12):
        r, c = rng.integers(20, size - 20, 2)
        if rng.random() < 0.5:
            obstacle[r, c : c + rng.integers(10, 40)] = True
        else:
            obstacle[r : r + rng.integers(10, 40), c] = True
    return obstacle


def test_window_gives_the_same_plan_as_the_full_map() -> None:
    checked = 0
    for seed in range(6):
        obstacle = cluttered_map(seed)
        rng = np.random.default_rng(100 + seed)
        goal = np.zeros_like(obstacle)
        goal[tuple(rng.integers(60, 140, 2))] = True
        for _ in range(4):
            agent = rng.uniform(60, 140, 2)
            heading = rng.uniform(-math.pi, math.pi)
            full = FMMPlanner(PlannerConfig(use_window=False)).plan(obstacle, goal, agent, heading, False)
            win = FMMPlanner(PlannerConfig(window_margin_m=1.5)).plan(obstacle, goal, agent, heading, False)
            if full.reason != "goal" or win.reason != "goal":
                continue  # the agent starts inside a wall or the window needed the full map
            assert win.action == full.action and win.short_term_goal_rc == full.short_term_goal_rc
            assert win.distance_to_goal_m == pytest.approx(full.distance_to_goal_m, abs=0.02)
            checked += 1
    assert checked >= 12


def test_field_reused_when_nothing_changed_and_recomputed_when_path_blocked() -> None:
    obstacle = np.zeros((120, 120), dtype=bool)
    goal = np.zeros_like(obstacle)
    goal[60, 100] = True
    planner = FMMPlanner(PlannerConfig())
    agent = (60.5, 20.5)
    heading = 0.0
    for _ in range(5):
        result = planner.plan(obstacle, goal, agent, heading, False, last_action=Action.TURN_LEFT)
        heading += TURN
    assert planner.stats["fmm_runs"] == 1 and planner.stats["reused"] == 4
    far = obstacle.copy()
    far[100:110, 10:30] = True  # behind, off the path: cannot shorten or block it
    result = planner.plan(far, goal, agent, heading, False, last_action=Action.TURN_LEFT)
    assert result.fmm_runs == 0
    on_path = far.copy()
    on_path[50:71, 60] = True  # across the straight line to the goal
    result = planner.plan(on_path, goal, agent, heading, False, last_action=Action.TURN_LEFT)
    assert result.fmm_runs == 1
    moved_goal = goal.copy()
    moved_goal[61, 100] = True
    assert planner.plan(on_path, moved_goal, agent, heading, False, last_action=Action.TURN_LEFT).fmm_runs == 1


def test_reused_field_decides_like_a_fresh_one_as_the_map_grows() -> None:
    occ = cluttered_map(7, size=160)
    goal = np.zeros_like(occ)
    goal[80, 140] = True
    rows, cols = np.mgrid[:160, :160]
    known = np.zeros_like(occ)
    planner = FMMPlanner(PlannerConfig())
    robot = PointRobot(occ, (80.5, 15.5), 0.0)
    for _ in range(60):
        known |= occ & (np.hypot(rows - robot.rc[0], cols - robot.rc[1]) * CELL < 2.0)
        mine = planner.plan(known, goal, robot.rc, robot.heading, False)
        fresh = FMMPlanner(PlannerConfig())
        fresh.collisions = planner.collisions  # same collisions, no cached field
        reference = fresh.plan(known, goal, robot.rc, robot.heading, False)
        assert mine.distance_to_goal_m == pytest.approx(reference.distance_to_goal_m, abs=0.05)
        if mine.goal_reached:
            break
        robot.act(mine.action)
    assert planner.stats["reused"] > 0


# ----------------------------------------------------------------------------- targets
def test_tracker_ignores_one_spurious_cell_but_accepts_a_persistent_object() -> None:
    tracker = TargetTracker.from_config(PlannerConfig(), (50, 50))
    spurious = np.zeros((50, 50), dtype=bool)
    spurious[5, 5] = True
    assert not tracker.update(spurious).any()
    for _ in range(5):  # one cell, however often: too small
        assert not tracker.update(spurious).any()
    chair = np.zeros((50, 50), dtype=bool)
    chair[20:23, 30:33] = True
    assert not tracker.update(chair).any()  # big enough, but seen once
    accepted = tracker.update(chair)
    assert np.array_equal(accepted, chair) and tracker.found
    tracker.reset()
    assert not tracker.found and tracker.counts.sum() == 0


def test_tracker_erosion_and_best_cluster() -> None:
    cfg = PlannerConfig(target_erosion_cells=1, target_cluster="best", min_target_frames=1)
    tracker = TargetTracker.from_config(cfg, (40, 40))
    line = np.zeros((40, 40), dtype=bool)
    line[5, 5:25] = True  # 20 cells, one wide: erodes away
    block = np.zeros((40, 40), dtype=bool)
    block[20:24, 20:24] = True  # 4x4 erodes to 2x2 = 4 cells
    other = np.zeros((40, 40), dtype=bool)
    other[30:34, 5:10] = True  # 4x5: more cells, more evidence after one frame
    assert np.array_equal(tracker.update(line | block | other), other)  # "best": one cluster
    tracker.update(block)
    tracker.update(block)
    assert np.array_equal(tracker.accepted_mask(), block)  # now the most evidence
    goal, stop = choose_goal(np.zeros((40, 40), dtype=bool), tracker.accepted_mask())
    assert stop and np.array_equal(goal, block)
    ltg = np.zeros((40, 40), dtype=bool)
    ltg[1, 1] = True
    goal, stop = choose_goal(ltg, np.zeros_like(ltg))
    assert not stop and np.array_equal(goal, ltg)


# ----------------------------------------------------------------------------- frontier, config
def test_frontier_mask_on_a_hand_made_map() -> None:
    explored = np.zeros((6, 6), dtype=bool)
    explored[:, :3] = True
    explored[4, 3] = True
    obstacle = np.zeros_like(explored)
    obstacle[2, 2] = True
    expected = np.zeros_like(explored)
    expected[[0, 1, 3, 5], 2] = True  # column 2 next to unexplored column 3, minus the obstacle
    expected[4, 3] = True  # the explored bump; (4, 2) now has only explored neighbours
    expected[4, 2] = False
    assert np.array_equal(frontier_mask(explored, obstacle), expected)
    assert not frontier_mask(np.ones((4, 4), dtype=bool), np.zeros((4, 4), dtype=bool)).any()


def test_planner_settings_are_validated_through_the_config() -> None:
    cfg = load_config("cpu", overrides=["planner.stop_margin_m=0.2"])
    assert cfg.planner.stop_margin_m == 0.2
    with pytest.raises(ConfigError, match="stop_metric"):
        load_config("cpu", overrides=["planner.stop_metric=manhattan"])
    with pytest.raises(ConfigError, match="planner.windw_margin_m"):
        load_config("cpu", overrides=["planner.windw_margin_m=1"])
