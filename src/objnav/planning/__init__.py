"""objnav.planning: the Fast Marching local policy, collision map, frontiers, goal denoising."""

from objnav.lazy import lazy_exports

__all__ = [
    "CollisionMap",
    "FMMPlanner",
    "PlanAttempt",
    "PlanReason",
    "PlanResult",
    "PlannerConfig",
    "TargetTracker",
    "choose_goal",
    "dilate",
    "dilation_radius_cells",
    "disk",
    "distance_field",
    "frontier_mask",
]
# Imported on first use: the fast marching brings scipy and scikit-fmm, and the config (read
# by every profile, the command line's help included) needs neither.
__getattr__, __dir__ = lazy_exports(__name__, {
    "CollisionMap": "collision", "PlannerConfig": "config", "dilate": "fmm", "dilation_radius_cells": "fmm",
    "disk": "fmm", "distance_field": "fmm", "frontier_mask": "frontier", "FMMPlanner": "planner",
    "PlanAttempt": "planner", "PlanReason": "planner", "PlanResult": "planner", "TargetTracker": "targets",
    "choose_goal": "targets",
}, globals())
