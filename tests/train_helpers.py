"""Tiny training set-ups shared by the training tests and test_learned.py (sizes only, no stubs)."""

from __future__ import annotations

from pathlib import Path

import torch

from objnav.train.config import Config, load_config
from objnav.task.dataset import SplitSpec

TRAIN_SPLIT = SplitSpec("traintiny", (900_301, 900_302), 3)
VAL_SPLIT = SplitSpec("valtiny", (900_311,), 2)
MAX_STEPS = 40
DECISION_INTERVAL = 10
# Order matters: each override is validated against the ones before it (crop before input).
TINY = [
    "sim.width=160", "sim.height=120",
    f"task.max_episode_steps={MAX_STEPS}", f"embodiment.decision_interval={DECISION_INTERVAL}",
    "mapping.global_cells=240", "mapping.local_cells=120", "mapping.recenter_margin_cells=20",
    "drq.crop_size=26", "drq.input_size=30", "drq.shift_pad=2", "drq.hidden_dim=32", "drq.feature_dim=8",
    "drq.batch_size=4", "drq.replay_capacity=200",
    "semexp.input_size=16", "semexp.hidden_size=32", "semexp.feature_size=32", "semexp.num_steps=3",
    "train.workers=2", "train.pool=inline", "train.houses=all", "train.eval_workers=1",
    "train.eval_episodes_per_scene=1",
]


def tiny_config(*extra: str) -> Config:
    return load_config("cpu", None, TINY + list(extra))


# Tiny DrQ runs (two streams of 40-step episodes).
HALF = 80
LAG_FRAMES = 240  # three rounds or more
STREAMS = 2  # train.workers of the tiny config
SEED_DECISIONS = 4
VOLATILE = ("update_seconds", "seconds", "wall_s", "paused_s", "train_s", "collect_s")  # timings differ between runs


def drq_config(frames: int, *extra: str) -> Config:
    return tiny_config(f"train.total_frames={frames}", f"drq.seed_decisions={SEED_DECISIONS}", *extra)


def assert_same(a, b, path: str = "") -> None:
    """Equal nested checkpoint values, tensors bit for bit; timings skipped."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            if key not in VOLATILE:
                assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b), path
    else:
        assert a == b, (path, a, b)


def train_kwargs(root: Path) -> dict:
    return dict(root=root, train_split=TRAIN_SPLIT, eval_split=VAL_SPLIT, progress=False, notice=lambda s: None)


def synthetic_episode(channels: int, size: int, decisions: int, seed: int, terminal: bool = False):
    """An EpisodeRollout of random binary maps and actions (for learner and checkpoint tests)."""
    import numpy as np

    from objnav.train.rollout import EpisodeRollout, EpisodeStats

    rng = np.random.default_rng(seed)
    obs = (rng.random((decisions + 1, channels, size, size)) < 0.2).astype(np.uint8) * 255
    stats = EpisodeStats("e", "s", False, 0.0, 1.0, 10 * decisions, decisions, 0.0, terminal, 0.0)
    return EpisodeRollout(
        goal=int(rng.integers(6)), obs=obs, actions=rng.uniform(-1, 1, (decisions, 2)).astype(np.float32),
        rewards=rng.normal(size=decisions).astype(np.float32), geodesic_m=np.zeros(decisions, np.float32),
        explored_m2=np.zeros(decisions, np.float32), decision_steps=np.arange(decisions) * 10,
        random=np.zeros(decisions, bool), orientations=rng.integers(0, 72, decisions + 1),
        values=rng.normal(size=decisions + 1).astype(np.float32),
        log_probs=rng.normal(size=decisions).astype(np.float32), terminal=terminal, stats=stats,
    )


class RewardLog:
    """The real env, keeping the reward of every step."""

    def __init__(self, env) -> None:
        self.env, self.rewards = env, []

    def step(self, action):
        out = self.env.step(action)
        self.rewards.append(out[1])
        return out

    def __getattr__(self, name):
        return getattr(self.env, name)
