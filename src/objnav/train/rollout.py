"""One training episode of the modular agent with a learned policy -> its decision transitions.

Every ``embodiment.decision_interval`` steps (sooner when the planner reached or lost its goal)
the modular agent asks the policy for a long-term goal; each such decision is one
transition (s, a, r, s', g, g', done):

- s: the policy input when deciding (the learner's compact copy, see ``DecisionRecord``);
  s' the next decision's s, or for the last decision the policy input at the episode's
  end (the window re-centred on the agent, as a decision would);
- r (:func:`decision_rewards`): ``train.reward_distance_coef`` x the sum of the env's
  per-step rewards (decrease of the geodesic distance to the success region, metres)
  over the decision's steps, + ``train.reward_explored_coef`` x the square metres of
  the explored channel that its steps added, + ``train.reward_success_bonus`` on the
  last decision of a successful episode;
- done: only for a true terminal, a STOP before the step limit. An episode cut by the
  limit -- the env's truncation, or the modular agent's own STOP at its last allowed
  step -- is not terminal: the learner bootstraps from s'.

Explored area is read from the global map at each decision (the map then includes that
step's frame) and after the last step, so the gains of all decisions add up to the
episode's explored area beyond the first decision's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np
import torch

from objnav.agents.base import Agent
from objnav.agents.episode import run_episode
from objnav.agents.learned import DecisionRecord, TrainablePolicy
from objnav.agents.modular import MAP_THRESHOLD, ModularAgent
from objnav.clock import Span, StopWatch
from objnav.eval.rollout import seed_everything
from objnav.mapping.channels import EXPLORED
from objnav.mapping.policy_maps import policy_input
from objnav.task.metrics import EpisodeResult
from objnav.train.config import TrainConfig
from objnav.types import Action


@dataclass
class EpisodeStats:
    """The finished episode's metrics (the env's final info) and its learning numbers."""

    episode_id: str
    scene_id: str
    success: bool
    spl: float
    dts: float
    steps: int
    decisions: int
    episode_return: float
    terminal: bool
    seconds: float  # running time: stops of the worker's process left out


@dataclass
class Transition:
    """One decision as the learners see it (maps uint8, see ``objnav.agents.learned``)."""

    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    goal: int
    next_goal: int
    done: bool


@dataclass
class EpisodeRollout:
    """An episode's T decisions; arrays with T + 1 rows include the final state s_T."""

    goal: int
    obs: np.ndarray  # (T + 1, C, S, S) uint8
    actions: np.ndarray  # (T, 2) float32
    rewards: np.ndarray  # (T,) float32, see decision_rewards
    geodesic_m: np.ndarray  # (T,) sum of the env's per-step rewards over each decision
    explored_m2: np.ndarray  # (T,) newly explored area over each decision
    decision_steps: np.ndarray  # (T,) the step at which each decision was taken
    random: np.ndarray  # (T,) bool, the decision's goal was drawn uniformly
    orientations: np.ndarray  # (T + 1,) SemExp's heading bins
    values: np.ndarray  # (T + 1,) SemExp's V(s); V(s_T) bootstraps a cut episode
    log_probs: np.ndarray  # (T,) SemExp's log pi(a | s)
    terminal: bool
    stats: EpisodeStats
    result: EpisodeResult | None = None  # the env's final metrics (None: a synthetic episode)

    @property
    def num_decisions(self) -> int:
        return len(self.actions)

    def transitions(self) -> Iterator[Transition]:
        last = self.num_decisions - 1
        for t in range(self.num_decisions):
            yield Transition(self.obs[t], self.actions[t], float(self.rewards[t]), self.obs[t + 1], self.goal,
                             self.goal, self.terminal and t == last)


def explored_area_m2(agent: ModularAgent) -> float:
    """Square metres of the agent's global map marked explored."""
    explored = agent.state.maps[0, EXPLORED] >= MAP_THRESHOLD
    return float(explored.sum()) * agent.mapping_cfg.cell_m ** 2


def final_policy_input(agent: ModularAgent, goal: int) -> torch.Tensor:
    """The policy input at the episode's end, the window re-centred as a decision would."""
    agent.state.recenter()
    return policy_input(agent.state, goal, agent.mapping_cfg)


def decision_rewards(geodesic_m: np.ndarray, explored_m2: np.ndarray, success: bool, cfg: TrainConfig) -> np.ndarray:
    """The reward of each decision (module docstring); float32 (T,)."""
    rewards = cfg.reward_distance_coef * np.asarray(geodesic_m, np.float64)
    rewards = rewards + cfg.reward_explored_coef * np.asarray(explored_m2, np.float64)
    if success and len(rewards):
        rewards[-1] += cfg.reward_success_bonus
    return rewards.astype(np.float32)


def step_limit(agent: ModularAgent, env: Any) -> int:
    """The step at which an episode is cut whatever the agent does."""
    return min(int(env.task_cfg.max_episode_steps), int(agent.cfg.max_steps))


class DecisionLog:
    """Per decision of a running episode: its step, the explored area then, the env's rewards.

    The modular agent decides inside ``act``; a decision is seen after that step's
    ``env.step`` (the map does not change in between, so the area is the one at the decision).
    """

    def __init__(self, policy: TrainablePolicy, sample: bool, seed: int, random_decisions: int) -> None:
        self.policy, self.sample, self.seed, self.random_decisions = policy, sample, seed, random_decisions
        self.geodesic: list[float] = []
        self.explored: list[float] = []
        self.steps_at: list[int] = []
        self.steps = 0
        self.terminated = False
        self._decisions = 0

    def start(self, env: Any, obs: dict[str, Any], info: dict[str, Any], agent: Agent) -> None:
        self.policy.begin_episode(self.seed, sample=self.sample, random_decisions=self.random_decisions, record=True)

    def step(self, obs: dict[str, Any], reward: float, terminated: bool, truncated: bool, info: dict[str, Any],
             agent: Agent, action: Action) -> None:
        assert isinstance(agent, ModularAgent)
        if agent.decisions > self._decisions:
            self._decisions = agent.decisions
            self.steps_at.append(self.steps)
            self.explored.append(explored_area_m2(agent))
            self.geodesic.append(0.0)
        if not self.geodesic:
            raise RuntimeError("the modular agent acted before its first decision (agent.max_steps too small?)")
        self.geodesic[-1] += float(reward)
        self.steps += 1
        self.terminated = terminated


def run_training_episode(
    env: Any,
    index: int,
    seed: int,
    agent: ModularAgent,
    policy: TrainablePolicy,
    cfg: TrainConfig,
    sample: bool,
    random_decisions: int = 0,
    watch: StopWatch | None = None,
) -> EpisodeRollout:
    """Run episode ``index`` of ``env`` with ``agent`` (whose policy is ``policy``); its
    seconds leave out the stops ``watch`` sees."""
    span = Span(watch)
    seed_everything(seed)
    log = DecisionLog(policy, sample, seed, random_decisions)
    run_episode(env, agent, agent.mapping_cfg, options={"episode_index": index}, seed=seed, observer=log)
    result = env.episode_result()
    geodesic, explored, steps_at, steps = log.geodesic, log.explored, log.steps_at, log.steps
    terminated = log.terminated
    explored.append(explored_area_m2(agent))
    goal = int(env.current_episode.goal_index)
    records: list[DecisionRecord] = list(policy.records)
    if len(records) != len(steps_at):
        raise RuntimeError(f"policy recorded {len(records)} decisions, the agent took {len(steps_at)}")
    heading = float(agent.state.pose[0, 2])
    final = policy.final_record(final_policy_input(agent, goal), heading, goal)
    gains = np.diff(np.asarray(explored, np.float64))
    geo = np.asarray(geodesic, np.float64)
    success = result.success
    rewards = decision_rewards(geo, gains, success, cfg)
    terminal = bool(terminated) and steps < step_limit(agent, env)
    all_records = records + [final]
    stats = EpisodeStats(
        episode_id=result.episode_id, scene_id=result.scene_id, success=success,
        spl=result.spl, dts=result.dts, steps=steps, decisions=len(records),
        episode_return=float(rewards.sum()), terminal=terminal, seconds=span.running_s(),
    )
    return EpisodeRollout(
        goal=goal,
        obs=np.stack([r.obs for r in all_records]),
        actions=np.stack([r.action for r in records]).astype(np.float32),
        rewards=rewards,
        geodesic_m=geo.astype(np.float32),
        explored_m2=gains.astype(np.float32),
        decision_steps=np.asarray(steps_at, np.int64),
        random=np.asarray([r.random for r in records], bool),
        orientations=np.asarray([r.orientation for r in all_records], np.int64),
        values=np.asarray([r.value for r in all_records], np.float32),
        log_probs=np.asarray([r.log_prob for r in records], np.float32),
        terminal=terminal,
        stats=stats,
        result=result,
    )
