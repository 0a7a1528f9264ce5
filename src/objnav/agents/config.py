"""Settings of the modular agent and of the classical long-term-goal baselines.

Kept free of torch so the run config (:mod:`objnav.train.config`) can compose it (section
``agent``) without importing the agent itself. :class:`AgentSections` names the sections
an agent is built from; the run config has them all.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol

from objnav.embodiment import Embodiment
from objnav.mapping.config import MappingConfig
from objnav.perception.config import PerceptionConfig
from objnav.planning.config import DistanceMetric, PlannerConfig

# The ObjectNav step limit (objnav.task.config.MAX_EPISODE_STEPS).
MAX_AGENT_STEPS = 500
# A frontier closer than this is reached after a step or two and shows little that is new;
# the nearest one beyond it is taken (any frontier when none is that far).
FRONTIER_MIN_DISTANCE_M = 1.0
# Frontier pieces smaller than this (holes in the explored channel) are ignored.
FRONTIER_MIN_CELLS = 3
# Frontier cells this close to the trajectory are dropped: the floor within ~1.4 m of the
# camera is out of view, so standing there never explores them.
FRONTIER_VISITED_RADIUS_M = 1.0


class DecisionCadence(str, enum.Enum):
    """When the modular agent asks its policy for a new long-term goal.

    ``FIXED``: exactly every ``embodiment.decision_interval`` steps (steps 0, 25, 50, ...):
    the paper's and SemExp's MDP, every transition spans the same number of steps. ``EARLY``:
    also as soon as the goal is reached (the next step) or is unreachable (within
    ``UNREACHABLE_RETRY_STEPS``), and when a policy asks for fewer steps
    (``GoalDecision.next_decision_in``): more, shorter decisions, none spent waiting at a
    reached goal.
    """

    FIXED = "fixed"
    EARLY = "early"


@dataclass
class AgentConfig:
    """The modular agent's loop (SPEC section 3) and its baseline policies.

    Steps between long-term-goal decisions: ``embodiment.decision_interval``, exactly with
    ``decision_cadence`` FIXED (the paper's); with EARLY (the default: what the agent did
    before the setting existed) sooner when a goal is reached or unreachable, or when a
    policy asks for fewer with ``GoalDecision.next_decision_in`` (the smaller applies).
    ``max_steps``: the agent's own safety limit; its ``max_steps``-th action is STOP, so an
    agent never runs past the task's limit and ends inside the region under either
    success protocol when it is there. ``stop_only_at_target``: a planner STOP that is not
    "target reached" (nothing reachable is left) becomes a turn plus a new decision,
    since stopping early can only fail. ``remember_bumps``: a blocked move leaves an
    obstacle cell for the rest of the episode (the planner's own collision map is cleared
    by its fallbacks, which let an agent bump into an unseen obstacle every step).
    Frontier baseline: ``frontier_metric`` says how "nearest" is measured (geodesic over
    the dilated obstacle map, or straight line); frontiers nearer than
    ``frontier_min_distance_m`` wait while farther ones exist, pieces under
    ``frontier_min_cells`` are ignored, and frontiers within ``frontier_visited_radius_m``
    of the trajectory are dropped (the camera's blind floor zone keeps them unexplored).
    ``device``: torch device of the map state.
    """

    max_steps: int = MAX_AGENT_STEPS
    decision_cadence: DecisionCadence = DecisionCadence.EARLY
    stop_only_at_target: bool = True
    remember_bumps: bool = True
    frontier_metric: DistanceMetric = DistanceMetric.GEODESIC
    frontier_min_distance_m: float = FRONTIER_MIN_DISTANCE_M
    frontier_min_cells: int = FRONTIER_MIN_CELLS
    frontier_visited_radius_m: float = FRONTIER_VISITED_RADIUS_M
    device: str = "cpu"

    def __post_init__(self) -> None:
        self.frontier_metric = DistanceMetric(self.frontier_metric)  # a plain string from code
        self.decision_cadence = DecisionCadence(self.decision_cadence)

    def validate(self) -> None:
        if self.max_steps < 1:
            raise ValueError("agent.max_steps must be >= 1")
        if self.frontier_min_distance_m < 0:
            raise ValueError("agent.frontier_min_distance_m must be >= 0")
        if self.frontier_visited_radius_m < 0:
            raise ValueError("agent.frontier_visited_radius_m must be >= 0")
        if self.frontier_min_cells < 1:
            raise ValueError("agent.frontier_min_cells must be >= 1")


class AgentSections(Protocol):
    """What an agent is built from: the body, perception, the map, the planner and the agent's own section."""

    embodiment: Embodiment
    perception: PerceptionConfig
    mapping: MappingConfig
    planner: PlannerConfig
    agent: AgentConfig
