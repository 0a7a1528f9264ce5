"""What the evaluation tests share: the tiny split, two scripted agents, the test config and
the walker's evaluation of the split that later tests compare with.

The fixtures ``cfg`` and ``walker_run`` are module-scoped; a test module imports them (with
``DATASET_SPLITS = [TINY]`` for conftest's ``root``), so each module evaluates the walker once.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from objnav.agents.base import Agent, EpisodeInfo
from objnav.train.config import Config, load_config
from objnav.eval.harness import EPISODES_FILE, evaluate
from objnav.eval.summary import EvalSummary
from objnav.task.dataset import SplitSpec
from objnav.types import Action, Observations

TINY = SplitSpec("evaltiny", (900_101, 900_102), 4)
PER_SCENE = 2
MAX_STEPS = 12


class TurnLeftAgent(Agent):
    """Always turns left: never moves, runs to the step limit."""

    name = "turn-left"

    def reset(self, info: EpisodeInfo) -> None:
        pass

    def act(self, obs: Observations) -> Action:
        return Action.TURN_LEFT


class SeededWalker(Agent):
    """Random forward/left/right from its seed, STOP after a seed-dependent number of steps."""

    name = "walker"

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.stop_at = int(self.rng.integers(3, MAX_STEPS + 3))  # some episodes hit the limit
        self.steps = 0

    def reset(self, info: EpisodeInfo) -> None:
        self.steps = 0

    def act(self, obs: Observations) -> Action:
        self.steps += 1
        if self.steps >= self.stop_at:
            return Action.STOP
        moves = (Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)
        return moves[int(self.rng.integers(len(moves)))]


def walker(cfg: Config, seed: int) -> Agent:
    return SeededWalker(seed)


def turn_left(cfg: Config, seed: int) -> Agent:
    return TurnLeftAgent()


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config("cpu", None, [f"task.max_episode_steps={MAX_STEPS}", "sim.width=160", "sim.height=120"])


def run(root: Path, cfg: Config, out: Path, factory=walker, name: str = "walker", **kw) -> EvalSummary:
    kw.setdefault("episodes_per_scene", PER_SCENE)
    return evaluate(name, cfg, TINY, out_dir=out, root=root, progress=False, agent_factory=factory, **kw)


@pytest.fixture(scope="module")
def walker_run(root: Path, cfg: Config, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("walker")
    run(root, cfg, out)
    return out


def lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / EPISODES_FILE).read_text().splitlines()]
