"""The contracts every agent and long-term-goal policy fits (ANCHORS ideas 2 and 3).

An :class:`Agent` turns :class:`~objnav.types.Observations` into actions; the built-in
simulator, Habitat or a real robot all feed it the same way. The modular agent asks a
:class:`LongTermGoalPolicy` "where to go" every ``decision_interval`` steps; random goal,
frontier, oracle, SemExp-PPO and DrQ policies all answer with one :class:`GoalDecision`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from objnav.types import Action, Observations

# The paper (and SemExp) choose a long-term goal every 25 steps.
DECISION_INTERVAL_STEPS = 25


@dataclass
class EpisodeInfo:
    """What an agent may know about an episode before its first step.

    ``privileged`` carries ground truth for oracle agents only (e.g. the true obstacle map
    and target cells in the agent's map frame); honest agents never read it.
    """

    episode_id: str = ""
    goal: int = 0
    privileged: dict[str, Any] = field(default_factory=dict)


class Agent(ABC):
    """Observations in, one action out; ``reset`` before each episode."""

    name: str = "agent"

    @abstractmethod
    def reset(self, info: EpisodeInfo) -> None:
        """Forget the last episode."""

    @abstractmethod
    def act(self, obs: Observations) -> Action:
        """The next action."""

    def debug_state(self) -> dict[str, Any]:
        """What a video or a picture may show (maps, goals, trajectory); empty by default."""
        return {}


@dataclass
class PolicyContext:
    """What a long-term-goal policy sees when it decides.

    ``policy_input`` is the (1, N, L, L) map tensor of :func:`objnav.mapping.policy_input`;
    ``local_maps`` the (K, L, L) local window as numpy (obstacle, explored, categories);
    ``agent_local_rc`` the agent's cell in that window; ``heading`` radians CCW from +x.
    """

    policy_input: torch.Tensor
    local_maps: np.ndarray
    agent_local_rc: np.ndarray
    heading: float
    goal: int
    step: int
    privileged: dict[str, Any] = field(default_factory=dict)


@dataclass
class GoalDecision:
    """A policy's answer: goal cell(s) in the local window and when to decide again.

    ``goal_mask`` (L, L) bool marks the goal cells; ``target_found`` tells the local policy
    the goal is the target itself (so it may STOP on arrival); ``action`` is the raw policy
    output kept for learning (e.g. the 2-D continuous DrQ action); ``next_decision_in``
    steps until the next decision (default :data:`DECISION_INTERVAL_STEPS`).
    """

    goal_mask: np.ndarray
    target_found: bool = False
    action: np.ndarray | None = None
    next_decision_in: int = DECISION_INTERVAL_STEPS
    extras: dict[str, Any] = field(default_factory=dict)


class LongTermGoalPolicy(ABC):
    """Chooses "where to go" from the semantic map."""

    name: str = "policy"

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
