"""SemExp's PPO learner of the training loop, on the same maps, reward and frame budget as DrQ.

Per round every stream runs whole episodes with the current policy (sampling) until it
has at least ``semexp.num_steps`` (20) decisions: SemExp's 20-decision rollout per env,
which is one 500-step episode at 25 steps per decision; an episode is never cut, so a
short one (an early STOP) is followed by another. The round's episodes, stream by stream,
fill one :class:`RolloutStorage` as a single sequence with ``mask = 0`` after each
episode's last decision, then :meth:`PPO.update` makes ``ppo_epochs`` (4) passes.

Episode ends follow the pipeline's rule (:mod:`objnav.train.rollout`): a true terminal
(STOP before the step limit) ends the return; an episode cut by the step limit is
bootstrapped by adding gamma * V(s_T) (the value the acting policy gave its last state)
to the last decision's reward. SemExp itself stops every return at the episode end.
``semexp.num_minibatches = 0`` (SemExp's "auto") resolves to max(streams // 2, 1) as if
every stream were one of SemExp's parallel envs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from objnav.agents.learned import decode_map
from objnav.agents.ppo import PPO, PpoUpdate, RolloutStorage
from objnav.agents.semexp import SemExpPolicy
from objnav.agents.semexp_config import ObsDtype
from objnav.train.config import Config
from objnav.train.learner import LearnerCounters, cpu_state
from objnav.train.rollout import EpisodeRollout

ROLLOUT_ENVS = 1  # the round's episodes form one sequence in the storage


def metric_columns(update: PpoUpdate) -> dict[str, float]:
    """The metrics.csv columns of one :meth:`PPO.update`."""
    return {"value_loss": update.value_loss, "action_loss": update.policy_loss, "entropy": update.entropy,
            "approx_kl": update.approx_kl}


def fill_storage(episodes: list[EpisodeRollout], obs_dtype: ObsDtype, gamma: float,
                 device: str | torch.device = "cpu") -> RolloutStorage:
    """One storage row per decision of ``episodes`` (see the module docstring)."""
    total = sum(ep.num_decisions for ep in episodes)
    first = episodes[0]
    storage = RolloutStorage(total, ROLLOUT_ENVS, tuple(first.obs.shape[1:]), obs_dtype=obs_dtype, device=device)

    def one(x: Any, dtype: torch.dtype) -> torch.Tensor:
        return torch.tensor([x], dtype=dtype)

    storage.set_initial(decode_map(first.obs[0])[None], one(int(first.orientations[0]), torch.long),
                        one(first.goal, torch.long))
    for k, ep in enumerate(episodes):
        last = ep.num_decisions - 1
        following = episodes[k + 1] if k + 1 < len(episodes) else None
        for t in range(ep.num_decisions):
            reward = float(ep.rewards[t])
            if t < last:
                nxt, orient, goal, mask = ep.obs[t + 1], int(ep.orientations[t + 1]), ep.goal, 1.0
            else:
                if not ep.terminal:
                    reward += gamma * float(ep.values[t + 1])
                mask = 0.0
                if following is not None:  # the next row starts the next episode
                    nxt, orient, goal = following.obs[0], int(following.orientations[0]), following.goal
                else:
                    nxt, orient, goal = ep.obs[t + 1], int(ep.orientations[t + 1]), ep.goal
            storage.insert(decode_map(nxt)[None], one(orient, torch.long), one(goal, torch.long),
                           torch.from_numpy(ep.actions[t])[None], one(float(ep.log_probs[t]), torch.float32),
                           one(float(ep.values[t]), torch.float32), one(reward, torch.float32),
                           one(mask, torch.float32))
    return storage


class PpoLearner(LearnerCounters):
    """SemExpPolicy + PPO, one update per round."""

    kind = "semexp"
    replay = None  # on-policy: each round's episodes only
    actor_lag_rounds = 0  # PPO learns on-policy: every round acts with the latest weights

    def __init__(self, cfg: Config, in_channels: int) -> None:
        super().__init__()
        self.cfg = cfg
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global RNG
            torch.manual_seed(cfg.seed)
            self.policy = SemExpPolicy(in_channels, cfg.semexp).to(cfg.train.device)
        minibatches = cfg.semexp.minibatches_for(cfg.train.workers)
        self.ppo = PPO(self.policy, dataclasses.replace(cfg.semexp, num_minibatches=minibatches), seed=cfg.seed)

    def round_settings(self, decisions_done: int, streams: int) -> list[dict[str, Any]]:
        return [{"min_decisions": self.cfg.semexp.num_steps, "min_frames": self.cfg.train.round_frames,
                 "random_decisions": 0, "sample": True} for _ in range(streams)]

    def policy_state(self) -> dict[str, Any]:
        """The policy's weights on the CPU, where the workers act."""
        return {"policy": cpu_state(self.policy.state_dict())}

    def learn(self, episodes: list[EpisodeRollout], decisions_before: int) -> dict[str, float]:
        if not episodes:
            return {}
        s = self.cfg.semexp
        span = self.update_span()
        device = self.cfg.train.device
        storage = fill_storage(episodes, s.obs_dtype, s.gamma, device)
        # Every sequence ends with mask 0, so the bootstrap value is never used.
        storage.compute_returns(torch.zeros(ROLLOUT_ENVS, device=device), s.gamma, s.gae_lambda, s.use_gae)
        update = self.ppo.update(storage)
        self.count_update(1, span)
        return metric_columns(update)

    def state_dict(self) -> dict[str, Any]:
        return self.ppo.state_dict()

    def load_state_dict(self, state: dict[str, Any], extra: dict[str, Any]) -> None:
        self.ppo.load_state_dict(state)
        self.load_counters(extra)
