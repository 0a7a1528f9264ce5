"""Planning on a window round agent and goal, and re-using a field, decide as the full map does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from objnav.planning import FMMPlanner, PlannerConfig
from objnav.types import Action
from planning_helpers import CELL, TURN, PointRobot, cluttered_map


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
