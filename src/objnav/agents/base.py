"""The contracts every agent and long-term-goal policy fits (ANCHORS ideas 2 and 3).

An :class:`Agent` turns :class:`~objnav.types.Observations` into actions; the built-in
simulator, Habitat or a real robot all feed it the same way. The modular agent asks a
:class:`LongTermGoalPolicy` "where to go" every ``decision_interval`` steps; random goal,
frontier, oracle, SemExp-PPO and DrQ policies all answer with one :class:`GoalDecision`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
import torch

from objnav.planning.planner import PlanAttempt, PlanReason
from objnav.types import Action, Observations


@dataclass(frozen=True)
class PrivilegedMaps:
    """Ground truth of one episode, every map (G, G) bool in the agent's global-map cells.

    Built by :func:`objnav.agents.adapters.privileged_maps` for agents that declare
    ``needs_privileged`` (the oracle); honest agents never get it.
    """

    obstacle: np.ndarray  # true obstacles (NavGrid obstacle band) and everything off the floor
    target: np.ndarray  # footprints of every instance of the goal category
    success_region: np.ndarray  # navigable cells within the success distance of a target
    navigable: np.ndarray  # the NavGrid's navigable cells (eroded by the agent radius)


@dataclass
class EpisodeInfo:
    """What an agent may know about an episode before its first step (``privileged``: see
    :class:`PrivilegedMaps`; None for honest agents)."""

    episode_id: str = ""
    goal: int = 0
    privileged: PrivilegedMaps | None = None


@dataclass
class MapDebugState:
    """Copies of what a map-building agent believes, for videos and pictures (one step).

    Global-map cells throughout ((row, col), continuous where a position is meant);
    ``global_maps`` (K, G, G) in the channel layout of :mod:`objnav.mapping.channels`;
    ``heading`` radians CCW from the start frame's +x; masks (G, G) bool unless named local.
    """

    step: int
    decisions: int
    global_maps: np.ndarray
    visited: np.ndarray
    local_maps: np.ndarray  # (K, L, L) the window of the last decision
    local_origin: np.ndarray  # (2,) the window's top-left global cell
    agent_rc: np.ndarray
    heading: float
    trajectory: np.ndarray  # (N, 2)
    long_term_goal: np.ndarray
    long_term_goal_local: np.ndarray | None  # (L, L) the policy's own goal mask
    goal_origin: np.ndarray  # (2,) window origin the goal was decided in
    target_cells: np.ndarray  # cells the goal tracker accepted as the target
    target_found: bool
    short_term_goal: tuple[int, int] | None
    reason: PlanReason | None  # why the planner chose the last action (None: no plan yet)
    attempts: tuple[PlanAttempt, ...]
    collision_map: np.ndarray | None
    bumped_cells: np.ndarray
    timings: dict[str, float]  # seconds per stage so far (perception, mapping, policy, planning)


class Agent(ABC):
    """Observations in, one action out; ``reset`` before each episode.

    ``needs_privileged``: whether ``reset`` must be given ground truth
    (:class:`PrivilegedMaps`); every episode runner honours it.
    """

    name: str = "agent"
    needs_privileged: bool = False

    @abstractmethod
    def reset(self, info: EpisodeInfo) -> None:
        """Forget the last episode."""

    @abstractmethod
    def act(self, obs: Observations) -> Action:
        """The next action."""

    def debug_state(self) -> MapDebugState | None:
        """What a video or a picture may show of the agent's beliefs; None: nothing to show."""
        return None


@dataclass
class PolicyContext:
    """What a long-term-goal policy sees when it decides.

    ``policy_input`` is the (1, N, L, L) map tensor of :func:`objnav.mapping.policy_input`;
    ``local_maps`` the (K, L, L) local window as numpy (obstacle, explored, categories);
    ``agent_local_rc`` the agent's cell in that window; ``local_origin_rc`` the window's
    top-left cell in the global map; ``heading`` radians CCW from +x; ``privileged``: the
    episode's ground truth, for policies that declare ``needs_privileged``.
    """

    policy_input: torch.Tensor
    local_maps: np.ndarray
    agent_local_rc: np.ndarray
    heading: float
    goal: int
    step: int
    local_origin_rc: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=np.int64))
    privileged: PrivilegedMaps | None = None


@dataclass
class GoalDecision:
    """A policy's answer: goal cell(s) in the local window and when to decide again.

    ``goal_mask`` (L, L) bool marks the goal cells; ``target_found`` tells the local policy
    the goal is the target itself (so it may STOP on arrival); ``action`` is the raw policy
    output kept for learning (e.g. the 2-D continuous DrQ action); ``next_decision_in``
    steps until the next decision (None: the body's ``decision_interval``).
    ``global_goal_mask`` (G, G): the goal in global cells instead of ``goal_mask`` (targets
    beyond the window); ``planner_obstacle`` (G, G): obstacles the planner uses instead of
    the mapped ones (the oracle's true map).
    """

    goal_mask: np.ndarray
    target_found: bool = False
    action: np.ndarray | None = None
    next_decision_in: int | None = None
    global_goal_mask: np.ndarray | None = None
    planner_obstacle: np.ndarray | None = None


class LongTermGoalPolicy(ABC):
    """Chooses "where to go" from the semantic map (``needs_privileged``: as on :class:`Agent`)."""

    name: str = "policy"
    needs_privileged: bool = False

    def reset(self) -> None:
        """Called at the start of every episode."""

    @abstractmethod
    def decide(self, ctx: PolicyContext) -> GoalDecision:
        """A long-term goal for the next ``next_decision_in`` steps."""


def goal_mask_from_cell(rc: tuple[int, int], shape: tuple[int, int]) -> np.ndarray:
    """One-cell goal mask, clipped into the window."""
    mask = np.zeros(shape, dtype=bool)
    r = int(np.clip(rc[0], 0, shape[0] - 1))
    c = int(np.clip(rc[1], 0, shape[1] - 1))
    mask[r, c] = True
    return mask
