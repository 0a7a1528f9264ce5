"""Target tracking, goal choice, frontiers and the planner's settings, on hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from objnav.config import ConfigError
from objnav.planning import PlannerConfig, TargetTracker, choose_goal, frontier_mask
from objnav.train.config import load_config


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
