"""``agent.decision_cadence``: FIXED decides exactly every interval (the paper's MDP), in
the agent loop and in the training transitions; EARLY also decides when a goal is reached.

The hand-built episode: an open 6 x 4 room, a chair behind a wall (out of view from the
start), and a policy that always asks for a point 0.5 m from the agent -- reached in a
few steps, so under EARLY the agent decides again long before 25 steps are up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from objnav.agents.base import GoalDecision, LongTermGoalPolicy, PolicyContext, goal_mask_from_cell
from objnav.agents.config import AgentConfig, DecisionCadence
from objnav.agents.episode import run_episode
from objnav.agents.learned import build_policy
from objnav.agents.modular import ModularAgent
from objnav.mapping.policy_maps import policy_channels
from objnav.sim.gltf_io import save_scene
from objnav.task.dataset import load_split
from objnav.task.env import ObjectNavEnv
from objnav.task.episodes import Episode
from objnav.train.api import resolve_config
from objnav.train.config import load_config
from objnav.train.rollout import run_training_episode
from scenes_helpers import make_room_scene
from train_helpers import DECISION_INTERVAL, MAX_STEPS, TRAIN_SPLIT, RewardLog, tiny_config

DATASET_SPLITS = [TRAIN_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

CFG = load_config("cpu")
INTERVAL = CFG.embodiment.decision_interval  # 25, the paper's
STEPS = 3 * INTERVAL + 5  # decisions at 0, 25, 50, 75 under FIXED
NEAR_CELLS = 10  # 0.5 m at 5 cm cells
ASKED_STEPS = 5  # a policy's own next_decision_in, below the interval


class NearGoalPolicy(LongTermGoalPolicy):
    """A goal NEAR_CELLS to the right of the agent in the local window; notes each decision's step."""

    name = "near"

    def __init__(self, next_decision_in: int | None = None) -> None:
        self.steps: list[int] = []
        self.next_decision_in = next_decision_in

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        self.steps.append(ctx.step)
        r, c = (int(v) for v in ctx.agent_local_rc)
        size = ctx.local_maps.shape[-1]
        return GoalDecision(goal_mask_from_cell((r, min(size - 1, c + NEAR_CELLS)), (size, size)),
                            next_decision_in=self.next_decision_in)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("cadence_scenes")
    room = make_room_scene(6.0, 4.0, inner_walls=[((3.0, 0.0), (3.1, 3.0))],
                           objects=[("chair", (4.5, 0.5, 0.0), (4.9, 0.9, 0.9))], name="walled")
    save_scene(room, root / "walled.glb")
    return root


def decision_steps(scenes: Path, cadence: DecisionCadence, policy: NearGoalPolicy) -> tuple[list[int], dict]:
    episode = Episode("walled-0", "walled.glb", (1.025, 2.025, 0.0), 0.0, "chair", 1.0, 1.0, None)
    env = ObjectNavEnv([episode], scenes, sim_cfg=CFG.sim, task_cfg=CFG.task.__class__(max_episode_steps=STEPS))
    agent = ModularAgent(policy, CFG.mapping, CFG.planner, AgentConfig(decision_cadence=cadence), body=CFG.embodiment)
    info = run_episode(env, agent, CFG.mapping)
    assert agent.decisions == len(policy.steps)
    return policy.steps, info


def test_fixed_cadence_decides_exactly_every_interval(scenes: Path) -> None:
    steps, info = decision_steps(scenes, DecisionCadence.FIXED, NearGoalPolicy())
    assert info["steps"] == STEPS  # no STOP: the chair stays behind its wall
    assert steps == [0, 25, 50, 75]
    # A policy asking for an earlier decision does not shorten the paper's interval.
    steps, _ = decision_steps(scenes, DecisionCadence.FIXED, NearGoalPolicy(next_decision_in=ASKED_STEPS))
    assert steps == [0, 25, 50, 75]


def test_early_cadence_decides_again_once_the_goal_is_reached(scenes: Path) -> None:
    steps, _ = decision_steps(scenes, DecisionCadence.EARLY, NearGoalPolicy())
    assert steps[0] == 0 and len(steps) > STEPS // INTERVAL + 1
    assert np.diff(steps).max() < INTERVAL  # every 0.5 m goal is reached well within 25 steps
    steps, _ = decision_steps(scenes, DecisionCadence.EARLY, NearGoalPolicy(next_decision_in=ASKED_STEPS))
    assert np.diff(steps).max() <= ASKED_STEPS


def test_profiles_choose_their_cadence() -> None:
    assert load_config("paper").agent.decision_cadence is DecisionCadence.FIXED
    assert AgentConfig().decision_cadence is DecisionCadence.EARLY  # the agent as it was before the setting
    assert load_config("cpu", overrides=["agent.decision_cadence=fixed"]).agent.decision_cadence is DecisionCadence.FIXED


@pytest.mark.parametrize("cadence", list(DecisionCadence))
def test_training_transitions_follow_the_cadence(root: Path, cadence: DecisionCadence) -> None:
    """Decision count, reward windows and replay transitions of one training episode."""
    cfg = resolve_config(tiny_config(f"agent.decision_cadence={cadence.value}"), "drq")
    policy = build_policy("drq", cfg, policy_channels(cfg.mapping))
    env = RewardLog(ObjectNavEnv(load_split(root, TRAIN_SPLIT), root / "scenes", sim_cfg=cfg.sim, task_cfg=cfg.task))
    agent = ModularAgent(policy, cfg.mapping, cfg.planner, cfg.agent, body=cfg.embodiment)
    episode = run_training_episode(env, 1, 11, agent, policy, cfg.train, sample=True)
    steps = episode.stats.steps
    assert steps == len(env.rewards) <= MAX_STEPS and episode.decision_steps[0] == 0
    if cadence is DecisionCadence.FIXED:
        assert list(episode.decision_steps) == list(range(0, steps, DECISION_INTERVAL))
    # Each transition's distance term is the env's reward summed over exactly its own steps.
    bounds = [*episode.decision_steps, steps]
    windows = [sum(env.rewards[a:b]) for a, b in zip(bounds, bounds[1:])]
    np.testing.assert_allclose(episode.geodesic_m, windows, rtol=1e-5, atol=1e-6)
    assert episode.num_decisions == len(episode.decision_steps) == len(list(episode.transitions()))

