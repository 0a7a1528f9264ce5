"""DrQ long-term-goal agent (paper Sec. III-C, equations (1)-(2), Algorithm 1).

Read top to bottom: networks, then :class:`DrqAgent` with ``act``,
``update_critic`` (equations (1) and (2)), ``update_actor`` (SAC actor and temperature
losses) and ``update`` (one step of Algorithm 1 on a replay batch), each reporting what it did
(:mod:`.drq_updates`).

Sharing, following DrQ (Kostrikov et al.) and the paper: one conv trunk (4 x conv 3x3, 32
channels, ReLU) belongs to the critic. Actor and critic each have their own FC + LayerNorm
+ tanh "encoder" head on top of it, so they have "separate encoders sharing the conv
weights". The actor reads the conv output without gradient (computed under ``no_grad``,
DrQ's ``detach``), so only the critic's optimiser moves the conv weights. The goal
category enters both heads as a one-hot vector concatenated to the 50-d features.

Targets: a target conv trunk and a target critic (FC + LayerNorm head, Q heads). After
each critic step (every ``critic_target_update_freq``) trunk and head move by tau_enc,
the Q heads by tau_Q. The action is the long-term goal, a point of the local map in
[-1, 1]^2 (:func:`action_to_cell`, :func:`cell_to_action`, in :mod:`.drq_cells`). Use::

    agent = DrqAgent(cfg.drq, in_channels=C_in, seed=cfg.seed)
    obs = agent.preprocess(maps)                       # (B, C_in, input_size^2): store this
    action = agent.act(maps, goal, sample=True)        # (B, 2); maps at any size >= input_size
    row, col = action_to_cell(action, local_cells)     # the goal cell of the local map
    step = agent.update(replay.sample(cfg.drq.batch_size))  # a DrqUpdate
"""

from __future__ import annotations

import copy
import functools
import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from objnav.agents.augment import centre_crop, make_augmentation
from objnav.agents.drq_cells import action_to_cell, cell_to_action  # noqa: F401  (re-exported: the action space)
from objnav.agents.nn_utils import eval_mode, frozen, mlp, orthogonal_init, soft_update
from objnav.agents.drq_config import ACTION_DIM, DrqConfig
from objnav.agents.drq_updates import ActorUpdate, CriticUpdate, DrqUpdate
from objnav.agents.replay import ReplayBatch
from objnav.sim.categories import NUM_GOALS

CONV_KERNEL = 3
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


# ---------------------------------------------------------------- networks
class ConvTrunk(nn.Module):
    """4 x (conv 3x3, 32 channels, ReLU), valid padding; stride ``first_stride`` then 1."""

    def __init__(self, in_channels: int, cfg: DrqConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i in range(cfg.conv_layers):
            layers.append(
                nn.Conv2d(in_channels if i == 0 else cfg.conv_channels, cfg.conv_channels, CONV_KERNEL,
                          stride=cfg.first_stride if i == 0 else 1)
            )
            layers.append(nn.ReLU())
        self.convs = nn.Sequential(*layers)
        self.out_dim = cfg.conv_channels * cfg.conv_out_size() ** 2

    def forward(self, x: Tensor) -> Tensor:
        return self.convs(x).flatten(1)


class FeatureHead(nn.Module):
    """FC to ``feature_dim``, LayerNorm, tanh: the per-network part of the encoder."""

    def __init__(self, conv_dim: int, feature_dim: int) -> None:
        super().__init__()
        self.fc = nn.Linear(conv_dim, feature_dim)
        self.norm = nn.LayerNorm(feature_dim)

    def forward(self, conv: Tensor) -> Tensor:
        return torch.tanh(self.norm(self.fc(conv)))


class Critic(nn.Module):
    """Clipped double Q (Q1, Q2), each an MLP on [features, one-hot goal, action]."""

    def __init__(self, conv_dim: int, num_goals: int, cfg: DrqConfig) -> None:
        super().__init__()
        self.head = FeatureHead(conv_dim, cfg.feature_dim)
        in_dim = cfg.feature_dim + num_goals + ACTION_DIM
        self.q1 = mlp(in_dim, cfg.hidden_dim, 1)
        self.q2 = mlp(in_dim, cfg.hidden_dim, 1)

    def forward(self, conv: Tensor, goal: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([self.head(conv), goal, action], dim=-1)
        return self.q1(x), self.q2(x)


class Actor(nn.Module):
    """Diagonal Gaussian policy: MLP on [features, one-hot goal] -> mean, log-std."""

    def __init__(self, conv_dim: int, num_goals: int, cfg: DrqConfig) -> None:
        super().__init__()
        self.head = FeatureHead(conv_dim, cfg.feature_dim)
        self.policy = mlp(cfg.feature_dim + num_goals, cfg.hidden_dim, 2 * ACTION_DIM)
        self.log_std_min, self.log_std_max = cfg.log_std_min, cfg.log_std_max

    def forward(self, conv: Tensor, goal: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self.policy(torch.cat([self.head(conv), goal], dim=-1)).chunk(2, dim=-1)
        # As DrQ: tanh, then affine into [log_std_min, log_std_max].
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (torch.tanh(log_std) + 1.0)
        return mu, log_std


def squashed_sample(mu: Tensor, log_std: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
    """a = tanh(mu + std * noise) and log pi(a), with the tanh change-of-variables term."""
    u = mu + log_std.exp() * noise
    log_prob = (-0.5 * noise.pow(2) - log_std - HALF_LOG_2PI).sum(-1, keepdim=True)
    # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|.
    log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1, keepdim=True)
    return torch.tanh(u), log_prob


ATANH_LIMIT = 1.0 - 1e-6  # keeps atanh of an action on the boundary finite


def squashed_log_prob(mu: Tensor, log_std: Tensor, action: Tensor) -> Tensor:
    """log pi(a | s) of given squashed actions ``a`` (B, 2): :func:`squashed_sample` inverted
    (the same change-of-variables term)."""
    u = torch.atanh(action.clamp(-ATANH_LIMIT, ATANH_LIMIT))
    return squashed_sample(mu, log_std, (u - mu) / log_std.exp())[1]


# ---------------------------------------------------------------- the agent
class DrqAgent:
    """SAC with DrQ's augmentation-averaged target (K) and Q loss (M)."""

    def __init__(
        self,
        cfg: DrqConfig,
        in_channels: int,
        num_goals: int = NUM_GOALS,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        self.cfg, self.in_channels, self.num_goals = cfg, in_channels, num_goals
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)  # every later draw
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global RNG
            torch.manual_seed(seed)
            self.encoder = ConvTrunk(in_channels, cfg)
            self.critic = Critic(self.encoder.out_dim, num_goals, cfg)
            self.actor = Actor(self.encoder.out_dim, num_goals, cfg)
            for net in (self.encoder, self.critic, self.actor):
                net.apply(orthogonal_init)
                net.to(self.device)
        self.encoder_target = copy.deepcopy(self.encoder)
        self.critic_target = copy.deepcopy(self.critic)
        self.log_alpha = torch.tensor(math.log(cfg.init_temperature), device=self.device, requires_grad=True)
        self.target_entropy = cfg.entropy_target
        self.augmentation = make_augmentation(cfg.augmentation, cfg)
        self.critic_updates = 0
        self.actor_updates = 0

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.exp()

    # The optimisers are built on first use (an update, a checkpoint): an agent that only
    # acts (evaluation, the demo, training's workers) never needs them, and a process's
    # first Adam imports torch._dynamo, 2-4 s. Only the critic's optimiser holds the conv
    # weights. Fused Adam: same update, ~3x faster on 2 cores (benchmarks/drq_update.py).
    @functools.cached_property
    def critic_opt(self) -> torch.optim.Adam:
        critic_params = [*self.encoder.parameters(), *self.critic.parameters()]
        return torch.optim.Adam(critic_params, lr=self.cfg.lr_critic, fused=True)

    @functools.cached_property
    def actor_opt(self) -> torch.optim.Adam:
        return torch.optim.Adam(self.actor.parameters(), lr=self.cfg.lr_actor, fused=True)

    @functools.cached_property
    def alpha_opt(self) -> torch.optim.Adam:
        return torch.optim.Adam([self.log_alpha], lr=self.cfg.lr_alpha)

    def _onehot(self, goal: Tensor) -> Tensor:
        return F.one_hot(goal.long(), self.num_goals).float()

    def _noise(self, rows: int) -> Tensor:
        return torch.randn((rows, ACTION_DIM), generator=self.generator, device=self.device)

    # ------------------------------------------------------------ inputs
    def preprocess(self, maps: Tensor) -> Tensor:
        """(B, C, S, S) maps -> (B, C, input_size, input_size) by adaptive max-pool (binary
        stays binary; a no-op at input_size). Store the result in the replay buffer."""
        maps = maps.to(self.device, torch.float32)
        if maps.ndim != 4 or maps.shape[1] != self.in_channels or maps.shape[-1] != maps.shape[-2]:
            raise ValueError(f"policy input must be (B, {self.in_channels}, S, S), got {tuple(maps.shape)}")
        if maps.shape[-1] == self.cfg.input_size:
            return maps
        if maps.shape[-1] < self.cfg.input_size:
            raise ValueError(f"map size {maps.shape[-1]} is below drq.input_size {self.cfg.input_size}")
        return F.adaptive_max_pool2d(maps, self.cfg.input_size)

    def augment_views(self, maps: Tensor, views: int) -> Tensor:
        """``views`` independent augmentations of preprocessed maps: (views, B, C, crop, crop)."""
        b = maps.shape[0]
        stacked = maps.unsqueeze(0).expand(views, *maps.shape).reshape(views * b, *maps.shape[1:])
        out = self.augmentation(stacked, self.generator)
        return out.reshape(views, b, *out.shape[1:])

    # ------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Tensor, goal: Tensor, sample: bool) -> Tensor:
        """Long-term goals (B, 2) in [-1, 1]: the centre crop of the map, a sample of pi
        (training) or its mode tanh(mu) (evaluation)."""
        x = centre_crop(self.preprocess(obs), self.cfg.crop_size)
        with eval_mode(self.encoder, self.actor):
            mu, log_std = self.actor(self.encoder(x), self._onehot(goal.to(self.device)))
        if not sample:
            return torch.tanh(mu)
        return squashed_sample(mu, log_std, self._noise(mu.shape[0]))[0]

    def acting_state(self) -> dict[str, Any]:
        """The weights :meth:`act` needs (conv trunk and actor), what a worker loads."""
        return {"encoder": self.encoder.state_dict(), "actor": self.actor.state_dict()}

    @torch.no_grad()
    def judge(self, obs: Tensor, goal: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        """min_j Q_j(s, a) and log pi(a | s) of given actions (B, 2) in states ``obs`` (B, C, S, S),
        on the centre crop as :meth:`act` sees it: what the critic thinks of what was done."""
        x = centre_crop(self.preprocess(obs), self.cfg.crop_size)
        conv, onehot = self.encoder(x), self._onehot(goal.to(self.device))
        mu, log_std = self.actor(conv, onehot)
        action = action.to(self.device, torch.float32)
        q1, q2 = self.critic(conv, onehot, action)
        return torch.min(q1, q2).squeeze(1), squashed_log_prob(mu, log_std, action).squeeze(1)

    @torch.no_grad()
    def soft_value(self, obs: Tensor, goal: Tensor, samples: int) -> Tensor:
        """V(s) = E_a~pi[min_j Q_j(s, a) - alpha log pi(a | s)] of states ``obs`` (B, C, S, S),
        estimated from ``samples`` actions each: (B,)."""
        x = centre_crop(self.preprocess(obs), self.cfg.crop_size)
        b = x.shape[0]
        conv = self.encoder(x).repeat(samples, 1)
        onehot = self._onehot(goal.to(self.device)).repeat(samples, 1)
        mu, log_std = self.actor(conv, onehot)
        action, log_prob = squashed_sample(mu, log_std, self._noise(samples * b))
        q1, q2 = self.critic(conv, onehot, action)
        return (torch.min(q1, q2) - self.alpha * log_prob).view(samples, b).mean(0)

    def random_action(self, batch: int) -> Tensor:
        """Uniform goals in [-1, 1]^2, for the ``seed_decisions`` first decisions."""
        return torch.rand((batch, ACTION_DIM), generator=self.generator, device=self.device) * 2.0 - 1.0

    # ------------------------------------------------------------ critic: equations (1), (2)
    @torch.no_grad()
    def compute_target(self, next_obs: Tensor, reward: Tensor, discount: Tensor, next_goal: Tensor) -> Tensor:
        """Equation (1) with SAC's entropy term, averaged over the K views of s':

        y_i = r_i + discount_i * 1/K sum_k [min_j Q'_j(f(s'_i, v'_ik), a'_ik, g'_i)
                                            - alpha log pi(a'_ik | f(s'_i, v'_ik), g'_i)],
        a'_ik ~ pi(. | f(s'_i, v'_ik), g'_i); Q' is the target critic (own conv trunk),
        pi the online actor. ``next_obs`` is (K, B, C, crop, crop); the noise of a'_ik is
        one (K * B, 2) standard normal draw from ``self.generator``, view-major. Returns
        (B, 1); ``discount`` is gamma * (1 - terminal).
        """
        k, b = next_obs.shape[:2]
        flat = next_obs.reshape(k * b, *next_obs.shape[2:])
        goal = self._onehot(next_goal).repeat(k, 1)
        mu, log_std = self.actor(self.encoder(flat), goal)
        next_action, log_prob = squashed_sample(mu, log_std, self._noise(k * b))
        q1, q2 = self.critic_target(self.encoder_target(flat), goal, next_action)
        value = (torch.min(q1, q2) - self.alpha * log_prob).view(k, b, 1).mean(0)
        return reward.view(b, 1) + discount.view(b, 1) * value

    def update_critic(self, obs: Tensor, action: Tensor, reward: Tensor, discount: Tensor, next_obs: Tensor,
                      goal: Tensor, next_goal: Tensor) -> CriticUpdate:
        """One critic step on augmented views: ``obs`` (M, B, C, crop, crop), ``next_obs`` (K, ...).

        Equation (2), for both Q heads: J_Q = 1/(N M) sum_{i,m} sum_j (Q_j(f(s_i, v_im),
        a_i, g_i) - y_i)^2. Then the target moves (Algorithm 1): the encoder (conv + FC +
        LayerNorm) by tau_enc, the Q heads by tau_Q, every critic_target_update_freq steps.
        """
        m, b = obs.shape[:2]
        target = self.compute_target(next_obs, reward, discount, next_goal)
        conv = self.encoder(obs.reshape(m * b, *obs.shape[2:]))
        q1, q2 = self.critic(conv, self._onehot(goal).repeat(m, 1), action.repeat(m, 1))
        target_m = target.repeat(m, 1)
        loss = F.mse_loss(q1, target_m) + F.mse_loss(q2, target_m)
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        self.critic_updates += 1
        if self.critic_updates % self.cfg.critic_target_update_freq == 0:
            self.update_targets()
        return CriticUpdate(loss=loss.item(), q1=q1.mean().item(), q2=q2.mean().item(), target=target.mean().item())

    def update_targets(self) -> None:
        soft_update(self.encoder_target, self.encoder, self.cfg.tau_enc)
        soft_update(self.critic_target.head, self.critic.head, self.cfg.tau_enc)
        soft_update(self.critic_target.q1, self.critic.q1, self.cfg.tau_q)
        soft_update(self.critic_target.q2, self.critic.q2, self.cfg.tau_q)

    # ------------------------------------------------------------ actor and temperature
    def update_actor(self, obs: Tensor, goal: Tensor) -> ActorUpdate:
        """SAC actor loss E[alpha log pi(a|s) - min_j Q_j(s, a)] and temperature loss
        E[alpha (-log pi - target_entropy)] on one view ``obs`` (B, C, crop, crop)."""
        with torch.no_grad():  # the stop-gradient: actor gradients never reach the convs
            conv = self.encoder(obs)
        onehot = self._onehot(goal)
        mu, log_std = self.actor(conv, onehot)
        action, log_prob = squashed_sample(mu, log_std, self._noise(obs.shape[0]))
        with frozen(self.critic):  # dQ/da only; the critic is not trained by this loss
            q1, q2 = self.critic(conv, onehot, action)
        actor_loss = (self.alpha.detach() * log_prob - torch.min(q1, q2)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        alpha_loss = (self.alpha * (-log_prob - self.target_entropy).detach()).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        self.actor_updates += 1
        return ActorUpdate(loss=actor_loss.item(), entropy=-log_prob.mean().item(), alpha_loss=alpha_loss.item(),
                           alpha=self.alpha.item())

    # ------------------------------------------------------------ one step of Algorithm 1
    def shape_reward(self, reward: Tensor) -> Tensor:
        """reward_scale * r, clipped to [-reward_clip, reward_clip] when set."""
        reward = reward * self.cfg.reward_scale
        clip = self.cfg.reward_clip
        return reward if clip is None else reward.clamp(-clip, clip)

    def update(self, batch: ReplayBatch) -> DrqUpdate:
        """Augment (M views of s, K of s'), update the critic, then the actor on view 1."""
        batch = batch.to(self.device)
        obs = self.augment_views(self.preprocess(batch.obs), self.cfg.num_q_augs)
        next_obs = self.augment_views(self.preprocess(batch.next_obs), self.cfg.num_target_augs)
        discount = self.cfg.gamma * batch.not_done
        batch_reward = batch.reward.mean().item()
        critic = self.update_critic(
            obs, batch.action, self.shape_reward(batch.reward), discount, next_obs, batch.goal, batch.next_goal
        )
        actor = self.update_actor(obs[0], batch.goal) if self.critic_updates % self.cfg.actor_update_freq == 0 else None
        return DrqUpdate(batch_reward=batch_reward, critic=critic, actor=actor)

    # ------------------------------------------------------------ checkpoints
    _MODULES = ("encoder", "encoder_target", "critic", "critic_target", "actor")
    _OPTIMS = ("critic_opt", "actor_opt", "alpha_opt")

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: getattr(self, name).state_dict() for name in self._MODULES + self._OPTIMS}
        state.update(
            log_alpha=self.log_alpha.detach().clone(),
            critic_updates=self.critic_updates,
            actor_updates=self.actor_updates,
            generator=self.generator.get_state(),
            in_channels=self.in_channels,
            num_goals=self.num_goals,
        )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (state["in_channels"], state["num_goals"]) != (self.in_channels, self.num_goals):
            raise ValueError(
                f"checkpoint is for {state['in_channels']} channels / {state['num_goals']} goals, "
                f"agent has {self.in_channels} / {self.num_goals}"
            )
        for name in self._MODULES + self._OPTIMS:
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.critic_updates, self.actor_updates = int(state["critic_updates"]), int(state["actor_updates"])
        self.generator.set_state(state["generator"])
