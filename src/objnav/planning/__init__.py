"""objnav.planning: the Fast Marching local policy, collision map, frontiers, goal denoising."""

from objnav.planning.collision import CollisionMap
from objnav.planning.config import PlannerConfig
from objnav.planning.fmm import dilate, dilation_radius_cells, disk, distance_field
from objnav.planning.frontier import frontier_mask
from objnav.planning.planner import FMMPlanner, PlanAttempt, PlanReason, PlanResult
from objnav.planning.targets import TargetTracker, choose_goal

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
