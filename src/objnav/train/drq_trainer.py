"""The DrQ learner of the training loop (paper Algorithm 1, on a CPU budget).

Per round every stream runs one whole episode (or whole episodes up to at least
``train.round_frames`` frames) with the current actor (sampling; the first
``drq.seed_decisions`` decisions of the run take uniformly random goals, shared out over
the streams), their decisions go into the :class:`ReplayBuffer`, and then
``drq.updates_per_decision`` :meth:`DrqAgent.update` calls run for every new decision
from the ``max(seed_decisions, learning_starts, batch_size)``-th on. The workers get the
new actor weights for the next round. Algorithm 1 updates after every environment step of
a single env; here the actor lags by at most one episode per stream, which lets the
episodes of several streams run in parallel. With ``drq.actor_lag_rounds: 1`` (the ``cpu``
profile) it lags one round more: each stream collects its next round with the weights of
before the last round's updates, as soon as its own round is in, while the learner runs
them (:mod:`objnav.train.schedule`), instead of waiting for the slowest stream and the
updates.

The replay stores the reward unscaled (``train`` section); ``drq.reward_scale`` and
``drq.reward_clip`` apply inside the update.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

from objnav.agents.drq import DrqAgent
from objnav.agents.drq_updates import DrqUpdate
from objnav.agents.learned import decode_map
from objnav.agents.replay import ReplayBuffer
from objnav.train.config import Config
from objnav.train.learner import LearnerCounters, cpu_state
from objnav.train.rollout import EpisodeRollout

MIN_DECISIONS = 1  # one decision, i.e. one whole episode per stream and round


def metric_columns(update: DrqUpdate) -> dict[str, float]:
    """The metrics.csv columns of one :meth:`DrqAgent.update`; the actor's only when it stepped
    the actor (``critic_q`` is Q_1's mean)."""
    columns = {"critic_loss": update.critic.loss, "critic_q": update.critic.q1}
    if update.actor is not None:
        columns |= {"actor_loss": update.actor.loss, "alpha": update.actor.alpha,
                    "actor_entropy": update.actor.entropy}
    return columns


class DrqLearner(LearnerCounters):
    """DrqAgent + ReplayBuffer, fed whole episodes of decisions."""

    kind = "drq"

    def __init__(self, cfg: Config, in_channels: int) -> None:
        super().__init__()
        d = cfg.drq
        self.cfg = cfg
        self.agent = DrqAgent(d, in_channels, device=cfg.train.device, seed=cfg.seed)
        self.replay = ReplayBuffer(d.replay_capacity, (in_channels, d.input_size, d.input_size),
                                   fractional_channels=d.replay_fractional_channels,
                                   extra_frames=d.replay_extra_frames, seed=cfg.seed, verbose=False)
        self.learn_start = max(d.seed_decisions, d.learning_starts, d.batch_size)
        self.actor_lag_rounds = d.actor_lag_rounds  # DrQ is off-policy: a staler actor is allowed

    # ------------------------------------------------------------ what the workers run
    def round_settings(self, decisions_done: int, streams: int) -> list[dict[str, Any]]:
        """Per stream: one episode, sampling, its share of the remaining random decisions."""
        left = max(0, self.cfg.drq.seed_decisions - decisions_done)
        share = math.ceil(left / streams) if left else 0
        return [{"min_decisions": MIN_DECISIONS, "min_frames": self.cfg.train.round_frames,
                 "random_decisions": share, "sample": True} for _ in range(streams)]

    def policy_state(self) -> dict[str, Any]:
        """The actor's weights on the CPU, where the workers act."""
        return {name: cpu_state(state) for name, state in self.agent.acting_state().items()}

    # ------------------------------------------------------------ learning
    def push(self, episode: EpisodeRollout) -> None:
        """The episode's transitions, s' of one decision being s of the next."""
        self.replay.start_episode(decode_map(episode.obs[0]), episode.goal)
        for transition in episode.transitions():
            self.replay.add(transition.action, transition.reward, decode_map(transition.next_obs),
                            transition.next_goal, terminal=transition.done)

    def learn(self, episodes: list[EpisodeRollout], decisions_before: int) -> dict[str, float]:
        """Store the round's episodes, then run the updates their decisions are due."""
        for episode in episodes:
            self.push(episode)
        new = sum(ep.num_decisions for ep in episodes)
        due = max(0, decisions_before + new - max(self.learn_start, decisions_before))
        count = due * self.cfg.drq.updates_per_decision
        if count == 0 or len(self.replay) < self.cfg.drq.batch_size:
            return {}
        sums: dict[str, float] = defaultdict(float)
        seen: dict[str, int] = defaultdict(int)
        span = self.update_span()
        for _ in range(count):  # each column is the mean over the updates that report it
            update = self.agent.update(self.replay.sample(self.cfg.drq.batch_size))
            for column, value in metric_columns(update).items():
                sums[column] += value
                seen[column] += 1
        self.count_update(count, span)
        return {column: sums[column] / seen[column] for column in sums}

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return self.agent.state_dict()

    def load_state_dict(self, state: dict[str, Any], extra: dict[str, Any]) -> None:
        self.agent.load_state_dict(state)
        self.load_counters(extra)
