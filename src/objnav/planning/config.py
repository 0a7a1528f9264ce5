"""Settings of the Fast Marching local policy, its collision map and goal denoising.

Geometry that another section owns (the map's cell size; the body's radius, step, turn and
success distance, :class:`objnav.embodiment.Embodiment`) is passed to
:class:`objnav.planning.planner.FMMPlanner` by whoever builds it; this section holds only
what the planner itself decides.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class DistanceMetric(str, enum.Enum):
    """How a distance on the map is measured."""

    GEODESIC = "geodesic"  # along the distance field round obstacles (what success is judged on)
    EUCLIDEAN = "euclidean"  # straight line (can see through a wall)


class Steering(str, enum.Enum):
    """How the short-term goal becomes an action (see ``PlannerConfig.steering``)."""

    ANGLE = "angle"
    LOOKAHEAD = "lookahead"


class TargetCluster(str, enum.Enum):
    """Which accepted target clusters are goals (see ``PlannerConfig.target_cluster``)."""

    ALL = "all"
    BEST = "best"


@dataclass
class PlannerConfig:
    """Fast Marching planner over the obstacle channel (SPEC section 3)."""

    # --- stopping --------------------------------------------------------------------
    # STOP at embodiment.success_distance_m - stop_margin_m: success is judged geodesically to the
    # object itself, and mapped target cells are only an estimate of it.
    stop_margin_m: float = 0.1
    # "geodesic": distance along the distance field (what success is judged on);
    # "euclidean": straight-line distance to the nearest target cell (can STOP behind a wall).
    stop_metric: DistanceMetric = DistanceMetric.GEODESIC
    # A goal that is not a target (a long-term goal, a frontier) counts as reached within this.
    goal_reached_m: float = 0.25

    # How the short-term goal becomes an action. "angle" (SemExp): turn while the short-term
    # goal is more than half a turn off the heading, else MOVE_FORWARD. "lookahead": score
    # the headings the turns can reach by the field at the end of one forward step (plus
    # turn_cost_m per turn) and turn towards the best, moving only along a clear line.
    steering: Steering = Steering.ANGLE
    turn_cost_m: float = 0.01

    # --- obstacle dilation and fallbacks ---------------------------------------------
    # Dilation radius in cells = ceil(embodiment.agent_radius_m / cell_m - 1e-6) (0.18 m at 5 cm -> 4).
    # When a goal is unreachable the radius shrinks one cell at a time down to this.
    min_dilation_cells: int = 1

    # --- where and how often to run fast marching -------------------------------------
    # Plan on a window around the agent and the goal cells, this much larger on each side.
    use_window: bool = True
    window_margin_m: float = 2.0
    # A window is kept while the agent stays this far inside it (re-using its field).
    window_keep_inside_m: float = 0.5
    # A goal not reachable inside the window is retried on the whole map before any fallback.
    full_map_before_fallback: bool = True
    # Re-use a distance field while nothing that can change the agent's next step has changed
    # (obstacles added away from its shortest path are proven harmless; removals force a
    # recompute). Tolerance of that proof, in cells, for the fast-marching error.
    reuse_field: bool = True
    reuse_tolerance_cells: float = 1.0
    # Additionally keep a field for up to this many plan() calls after an obstacle change the
    # proof cannot clear (0: never; cheaper but the plan may cut through new obstacles).
    stale_reuse_steps: int = 0
    # scikit-fmm's order (1 or 2); 2 is more accurate along diagonals, 1 about 25% faster.
    fmm_order: int = 2

    # --- collision map ---------------------------------------------------------------
    # A MOVE_FORWARD that moved less than this fraction of the commanded step was blocked.
    collision_min_fraction: float = 0.2
    # Blocked cells: a rectangle ahead of the agent, from its body's front (the body's radius
    # ahead of its centre) this deep, and this wide (None: the body's diameter).
    collision_depth_m: float = 0.15
    collision_width_m: float | None = None

    # --- goal denoising (TargetTracker) ----------------------------------------------
    # A target cluster (8-connected cells seen at least once) is accepted when it has at
    # least min_target_cells cells AND was seen in at least min_target_frames updates
    # (OR when target_require_both is false).
    min_target_cells: int = 4
    min_target_frames: int = 2
    target_require_both: bool = True
    # Erode the detections by this many cells before clustering (0: no erosion); a cluster
    # that erodes away is rejected, a surviving one keeps all its cells.
    target_erosion_cells: int = 0
    # "all": every accepted cluster is a goal (the planner goes to the nearest);
    # "best": only the accepted cluster with the most evidence.
    target_cluster: TargetCluster = TargetCluster.ALL

    def __post_init__(self) -> None:
        # Plain strings (a constructor call in code) become the enums; a bad one raises.
        self.stop_metric = DistanceMetric(self.stop_metric)
        self.steering = Steering(self.steering)
        self.target_cluster = TargetCluster(self.target_cluster)

    def validate(self) -> None:
        if self.stop_margin_m < 0:
            raise ValueError("planner.stop_margin_m must be >= 0 (and below embodiment.success_distance_m)")
        if self.turn_cost_m < 0:
            raise ValueError("planner.turn_cost_m must be >= 0")
        if self.goal_reached_m < 0:
            raise ValueError("planner.goal_reached_m must be >= 0")
        if self.min_dilation_cells < 0:
            raise ValueError("planner.min_dilation_cells must be >= 0")
        if self.window_margin_m < 0 or self.window_keep_inside_m < 0:
            raise ValueError("planner.window_margin_m and planner.window_keep_inside_m must be >= 0")
        if self.reuse_tolerance_cells < 0 or self.stale_reuse_steps < 0:
            raise ValueError("planner.reuse_tolerance_cells and planner.stale_reuse_steps must be >= 0")
        if self.fmm_order not in (1, 2):
            raise ValueError(f"planner.fmm_order must be 1 or 2, got {self.fmm_order}")
        if not 0 < self.collision_min_fraction <= 1:
            raise ValueError("planner.collision_min_fraction must be in (0, 1]")
        if self.collision_depth_m <= 0 or (self.collision_width_m is not None and self.collision_width_m <= 0):
            raise ValueError("planner.collision_depth_m and planner.collision_width_m must be positive")
        if self.min_target_cells < 1 or self.min_target_frames < 1:
            raise ValueError("planner.min_target_cells and planner.min_target_frames must be >= 1")
        if self.target_erosion_cells < 0:
            raise ValueError("planner.target_erosion_cells must be >= 0")
