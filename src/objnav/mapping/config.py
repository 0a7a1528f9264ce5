"""Settings of the semantic mapper and of the policy input built from its maps."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

MAP_CELL_M = 0.05
# Map-size rule: the agent starts at the centre of the global map, so half its side must
# reach the farthest target of any val episode (every instance of the target category, its
# footprint's farthest corner) plus the success distance, rounded up to whole 2 m steps.
# The farthest target is `objnav data stats`' row "largest start-to-target distance" of
# the default dataset's val split (v2: 12.72 m, beyond the 12 m of SemExp's 480-cell map).
VAL_MAX_START_TO_TARGET_M = 12.72
MAP_TARGET_MARGIN_M = 1.0  # the success distance: an agent may stop this far beyond a target
MAP_SIZE_STEP_CELLS = 40
GLOBAL_MAP_CELLS = MAP_SIZE_STEP_CELLS * math.ceil(
    2 * (VAL_MAX_START_TO_TARGET_M + MAP_TARGET_MARGIN_M) / MAP_CELL_M / MAP_SIZE_STEP_CELLS
)  # 560 cells, 28 m
LOCAL_MAP_CELLS = 240  # 12 m window re-centred on the agent
NUM_CATEGORIES = 6  # the ObjectNav goal categories (objnav.sim.categories.GOAL_CATEGORIES)
# Adjacent pixels whose points lie at most this far apart (3-D) are taken to see one
# surface, and the gap between them is filled with points (far floor at 160x120 is sampled
# every ~25 cm radially, which would leave holes in the explored channel).
FILL_MAX_GAP_M = 0.3
LOCATION_RADIUS_CELLS = 1  # current location drawn as a (2r+1)^2 square
RECENTER_MARGIN_CELLS = 40  # re-centre the window when the agent gets this close to its edge


class GoalChannel(enum.StrEnum):
    """Where the target's category channel goes in the policy input (:mod:`objnav.mapping.policy_maps`)."""

    NONE = "none"  # nowhere special: the categories in table order
    FIRST = "first"  # the target's channel first, the others after it in table order
    EXTRA = "extra"  # an extra copy of the target's channel in front of all categories


@dataclass
class MappingConfig:
    """Semantic map geometry and projection settings (SPEC section 3). K = 2 + num_categories.

    The obstacle height band is the body's (:class:`objnav.embodiment.Embodiment`).

    ``min_points_per_cell``: a cell becomes obstacle (or category c) only when at least this
    many points of one frame fall into it (1 maps every point; 2 or more ignores stray
    single points at the cost of thin far structures). Explored uses every point.
    ``category_min_score``: a segmenter score below this does not label a point.
    ``map_range_m``: points farther than this (z-depth) are not mapped; None maps up to the
    sensor's far limit. ``drop_nan_depth``: drop NaN depth pixels instead of raising.
    ``goal_channel`` (policy input): "none" keeps the categories in table order; "first" puts
    the target's category channel first and the others after it in table order; "extra"
    adds the target's channel first, in front of all categories in table order.
    """

    cell_m: float = MAP_CELL_M
    global_cells: int = GLOBAL_MAP_CELLS
    local_cells: int = LOCAL_MAP_CELLS
    num_categories: int = NUM_CATEGORIES
    min_points_per_cell: int = 1
    category_min_score: float = 0.5
    map_range_m: float | None = None
    drop_nan_depth: bool = False
    fill_max_gap_m: float = FILL_MAX_GAP_M
    location_radius_cells: int = LOCATION_RADIUS_CELLS
    recenter_margin_cells: int = RECENTER_MARGIN_CELLS
    goal_channel: GoalChannel = GoalChannel.NONE

    def validate(self) -> None:
        if self.local_cells > self.global_cells:
            raise ValueError("mapping.local_cells must not exceed mapping.global_cells")
        if self.local_cells <= 0 or self.global_cells <= 0:
            raise ValueError("mapping.local_cells and mapping.global_cells must be positive")
        if self.cell_m <= 0:
            raise ValueError("mapping.cell_m must be positive")
        if self.num_categories < 0:
            raise ValueError("mapping.num_categories must be >= 0")
        if self.min_points_per_cell < 1:
            raise ValueError("mapping.min_points_per_cell must be >= 1")
        if not 0.0 < self.category_min_score <= 1.0:
            raise ValueError("mapping.category_min_score must be in (0, 1]")
        if self.map_range_m is not None and self.map_range_m <= 0:
            raise ValueError("mapping.map_range_m must be positive (or null for the sensor range)")
        if self.fill_max_gap_m < 0:
            raise ValueError("mapping.fill_max_gap_m must be >= 0 (0 disables gap filling)")
        if self.location_radius_cells < 0:
            raise ValueError("mapping.location_radius_cells must be >= 0")
        if not 0 <= self.recenter_margin_cells < self.local_cells // 2:
            raise ValueError("mapping.recenter_margin_cells must be in [0, local_cells / 2)")
