"""PPO for the SemExp global policy: rollout storage, returns / GAE and the clipped update.

Time-step convention of the storage (one row per global decision):
``obs[t]`` is what the policy saw when it chose ``actions[t]``; ``rewards[t]`` is what
that decision earned; ``masks[t + 1]`` is 0 when the episode ended during decision ``t``
(so ``obs[t + 1]`` starts a new episode and nothing is bootstrapped across it). Row
``num_steps`` of ``obs``/``masks`` carries over to the next rollout.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import torch
from torch import nn

from objnav.agents.semexp import ACTION_DIM
from objnav.agents.semexp_config import ObsDtype, SemExpConfig
from objnav.config import choice

UINT8_SCALE = 255.0
ADVANTAGE_EPS = 1e-5  # added to the std when normalising advantages (SemExp)
_STORE_DTYPE = {ObsDtype.UINT8: torch.uint8, ObsDtype.FLOAT16: torch.float16, ObsDtype.FLOAT32: torch.float32}


class ActorCritic(Protocol):
    """What PPO needs from a policy (``SemExpPolicy`` satisfies it)."""

    def evaluate_actions(
        self, obs: torch.Tensor, orientation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]: ...

    def parameters(self) -> Iterator[nn.Parameter]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> Any: ...


def encode_obs(obs: torch.Tensor, obs_dtype: ObsDtype | str) -> torch.Tensor:
    """Map in [0, 1] -> storage dtype; uint8 keeps 1/255 steps, so binary maps are exact."""
    obs_dtype = choice(ObsDtype, obs_dtype, "obs_dtype")
    if obs_dtype != ObsDtype.UINT8:
        return obs.to(_STORE_DTYPE[obs_dtype])
    if obs.numel() and (float(obs.min()) < 0.0 or float(obs.max()) > 1.0):
        raise ValueError("uint8 rollout storage needs maps in [0, 1]; use obs_dtype float16/float32 otherwise")
    return torch.round(obs * UINT8_SCALE).to(torch.uint8)


def decode_obs(stored: torch.Tensor) -> torch.Tensor:
    """Storage dtype -> float32 map in [0, 1]."""
    if stored.dtype == torch.uint8:
        return stored.float() / UINT8_SCALE
    return stored.float()


def discounted_returns(
    rewards: torch.Tensor,
    values: torch.Tensor,
    masks: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
    use_gae: bool,
) -> torch.Tensor:
    """Return targets (T + 1, N) from rewards (T, N), values (T + 1, N), masks (T + 1, N).

    With GAE: A_t = sum_k (gamma lambda)^k delta_{t+k}, delta_t = r_t + gamma m_{t+1}
    V_{t+1} - V_t, target A_t + V_t. Without: R_t = r_t + gamma m_{t+1} R_{t+1},
    R_T = V(s_T). ``values[T]`` is replaced by ``next_value``.
    """
    steps = rewards.shape[0]
    values = values.clone()
    values[steps] = next_value
    returns = torch.zeros_like(values)
    returns[steps] = next_value
    gae = torch.zeros_like(next_value)
    for t in reversed(range(steps)):
        if use_gae:
            delta = rewards[t] + gamma * masks[t + 1] * values[t + 1] - values[t]
            gae = delta + gamma * gae_lambda * masks[t + 1] * gae
            returns[t] = gae + values[t]
        else:
            returns[t] = rewards[t] + gamma * masks[t + 1] * returns[t + 1]
    return returns


def clipped_policy_loss(
    log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor, clip: float
) -> torch.Tensor:
    """-mean(min(r A, clip(r, 1 - c, 1 + c) A)), r = exp(log_prob - old_log_prob)."""
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
    return -torch.min(ratio * advantages, clipped * advantages).mean()


def value_loss(
    values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor, clip: float, clipped: bool
) -> torch.Tensor:
    """0.5 mean squared error; clipped: the worse of the raw and the clip-limited prediction."""
    raw = (values - returns).pow(2)
    if not clipped:
        return 0.5 * raw.mean()
    limited = old_values + (values - old_values).clamp(-clip, clip)
    return 0.5 * torch.max(raw, (limited - returns).pow(2)).mean()


class RolloutStorage:
    """Fixed-size buffer of ``num_steps`` decisions of ``num_envs`` environments."""

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_shape: tuple[int, ...],
        obs_dtype: ObsDtype | str = ObsDtype.UINT8,
        action_dim: int = ACTION_DIM,
        device: str | torch.device = "cpu",
    ) -> None:
        if num_steps <= 0 or num_envs <= 0:
            raise ValueError(f"num_steps and num_envs must be positive, got {num_steps}, {num_envs}")
        obs_dtype = choice(ObsDtype, obs_dtype, "obs_dtype")
        self.num_steps, self.num_envs = num_steps, num_envs
        self.obs_shape, self.obs_dtype = tuple(obs_shape), obs_dtype
        steps, envs = num_steps, num_envs

        def zeros(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.zeros(*shape, dtype=dtype, device=device)

        self.obs = zeros(steps + 1, envs, *self.obs_shape, dtype=_STORE_DTYPE[obs_dtype])
        self.orientations = zeros(steps + 1, envs, dtype=torch.long)
        self.goals = zeros(steps + 1, envs, dtype=torch.long)
        self.actions = zeros(steps, envs, action_dim)
        self.log_probs = zeros(steps, envs)
        self.values = zeros(steps + 1, envs)
        self.rewards = zeros(steps, envs)
        self.masks = torch.ones(steps + 1, envs, device=device)
        self.returns = zeros(steps + 1, envs)
        self.step = 0
        self.returns_ready = False

    def _check_obs(self, obs: torch.Tensor) -> None:
        if tuple(obs.shape) != (self.num_envs, *self.obs_shape):
            raise ValueError(f"obs must be {(self.num_envs, *self.obs_shape)}, got {tuple(obs.shape)}")

    def set_initial(self, obs: torch.Tensor, orientation: torch.Tensor, goal: torch.Tensor) -> None:
        """The observation of the first decision (after the environments reset)."""
        self._check_obs(obs)
        self.obs[0].copy_(encode_obs(obs, self.obs_dtype))
        self.orientations[0].copy_(orientation)
        self.goals[0].copy_(goal)

    def insert(
        self,
        next_obs: torch.Tensor,
        next_orientation: torch.Tensor,
        next_goal: torch.Tensor,
        action: torch.Tensor,
        log_prob: torch.Tensor,
        value: torch.Tensor,
        reward: torch.Tensor,
        mask: torch.Tensor,
    ) -> None:
        """Record decision ``step`` (action, log-prob, value, reward) and what followed it.

        ``mask`` is 0 for an environment whose episode ended during this decision;
        ``next_obs`` is then the first map of its new episode.
        """
        if self.step >= self.num_steps:
            raise RuntimeError(f"rollout is full ({self.num_steps} steps): call after_update() first")
        self._check_obs(next_obs)
        t = self.step
        # detach: a rollout is data, it must not hold on to the acting graph.
        self.obs[t + 1].copy_(encode_obs(next_obs.detach(), self.obs_dtype))
        self.orientations[t + 1].copy_(next_orientation)
        self.goals[t + 1].copy_(next_goal)
        self.actions[t].copy_(action.detach())
        self.log_probs[t].copy_(log_prob.detach())
        self.values[t].copy_(value.detach())
        self.rewards[t].copy_(reward)
        self.masks[t + 1].copy_(mask)
        self.step += 1
        self.returns_ready = False

    @property
    def is_full(self) -> bool:
        return self.step == self.num_steps

    def after_update(self) -> None:
        """Carry the last observation over as the first of the next rollout."""
        self.obs[0].copy_(self.obs[-1])
        self.orientations[0].copy_(self.orientations[-1])
        self.goals[0].copy_(self.goals[-1])
        self.masks[0].copy_(self.masks[-1])
        self.step = 0
        self.returns_ready = False

    def compute_returns(self, next_value: torch.Tensor, gamma: float, gae_lambda: float, use_gae: bool) -> None:
        """Fill ``returns`` (and ``values[T]``) once the rollout is full."""
        if not self.is_full:
            raise RuntimeError(f"rollout holds {self.step} of {self.num_steps} steps; returns need a full one")
        self.values[-1].copy_(next_value)
        self.returns.copy_(
            discounted_returns(self.rewards, self.values, self.masks, next_value, gamma, gae_lambda, use_gae)
        )
        self.returns_ready = True

    def advantages(self, normalize: bool) -> torch.Tensor:
        """returns - values (T, N), optionally standardised over the whole rollout."""
        adv = self.returns[:-1] - self.values[:-1]
        if normalize:
            adv = (adv - adv.mean()) / (adv.std() + ADVANTAGE_EPS)
        return adv

    def minibatches(
        self, advantages: torch.Tensor, num_minibatches: int, generator: torch.Generator | None = None
    ) -> Iterator[dict[str, torch.Tensor]]:
        """Shuffled minibatches over all T x N decisions (the policy is feed-forward)."""
        total = self.num_steps * self.num_envs
        if not 1 <= num_minibatches <= total:
            raise ValueError(f"num_minibatches must be in [1, {total}] for this rollout, got {num_minibatches}")
        order = torch.randperm(total, generator=generator)
        flat_obs = self.obs[:-1].reshape(total, *self.obs_shape)
        for chunk in torch.tensor_split(order, num_minibatches):
            idx = chunk.to(self.obs.device)
            yield {
                "obs": decode_obs(flat_obs[idx]),
                "orientation": self.orientations[:-1].reshape(total)[idx],
                "goal": self.goals[:-1].reshape(total)[idx],
                "action": self.actions.reshape(total, -1)[idx],
                "old_log_prob": self.log_probs.reshape(total)[idx],
                "old_value": self.values[:-1].reshape(total)[idx],
                "return": self.returns[:-1].reshape(total)[idx],
                "advantage": advantages.reshape(total)[idx],
            }


@dataclass(frozen=True)
class PpoUpdate:
    """One :meth:`PPO.update`: means over its ``ppo_epochs`` x minibatches gradient steps,
    and how well the rollout's values fit its returns."""

    value_loss: float  # :func:`value_loss`, before value_loss_coef
    policy_loss: float  # :func:`clipped_policy_loss` (SemExp's "action loss")
    entropy: float  # of the policy's Gaussian, before entropy_coef
    approx_kl: float  # E[r - 1 - log r], r = pi(a | s) / pi_old(a | s): KL(pi_old || pi) estimated
    clip_fraction: float  # share of decisions with |r - 1| > clip_param
    grad_norm: float  # total gradient norm before clipping to max_grad_norm
    explained_variance: float  # 1 - Var(R - V) / Var(R) over the rollout (V: the stored values); 0 if Var(R) = 0
    num_updates: int  # PPO updates so far, this one included


class PPO:
    """Clipped-surrogate PPO with an entropy bonus and global gradient-norm clipping."""

    def __init__(self, policy: ActorCritic, cfg: SemExpConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or SemExpConfig()
        self.cfg.validate()
        self.policy = policy
        self.params = [p for p in policy.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=self.cfg.lr, eps=self.cfg.adam_eps)
        self.generator = torch.Generator().manual_seed(seed)  # minibatch shuffling
        self.num_updates = 0

    def apply_gradients(self, loss: torch.Tensor) -> float:
        """Backward, clip the total gradient norm to ``max_grad_norm``, step; returns the norm before clipping."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
        self.optimizer.step()
        return float(norm)

    def update(self, storage: RolloutStorage) -> PpoUpdate:
        """``ppo_epochs`` passes over a full rollout with computed returns."""
        if not storage.returns_ready:
            raise RuntimeError("call storage.compute_returns(...) on a full rollout before PPO.update")
        cfg = self.cfg
        advantages = storage.advantages(cfg.normalize_advantages)
        num_minibatches = cfg.minibatches_for(storage.num_envs)
        value_sum = policy_sum = entropy_sum = kl_sum = clip_sum = norm_sum = 0.0
        count = 0
        for _ in range(cfg.ppo_epochs):
            for batch in storage.minibatches(advantages, num_minibatches, self.generator):
                values, log_probs, entropy = self.policy.evaluate_actions(
                    batch["obs"], batch["orientation"], batch["goal"], batch["action"]
                )
                policy_loss = clipped_policy_loss(log_probs, batch["old_log_prob"], batch["advantage"], cfg.clip_param)
                v_loss = value_loss(values, batch["old_value"], batch["return"], cfg.clip_param,
                                    cfg.use_clipped_value_loss)
                entropy = entropy.mean()
                loss = cfg.value_loss_coef * v_loss + policy_loss - cfg.entropy_coef * entropy
                norm_sum += self.apply_gradients(loss)
                with torch.no_grad():
                    log_ratio = log_probs - batch["old_log_prob"]
                    kl_sum += float((torch.exp(log_ratio) - 1.0 - log_ratio).mean())
                    clip_sum += float(((log_ratio.exp() - 1.0).abs() > cfg.clip_param).float().mean())
                value_sum += v_loss.item()
                policy_sum += policy_loss.item()
                entropy_sum += entropy.item()
                count += 1
        self.num_updates += 1
        returns, values = storage.returns[:-1], storage.values[:-1]
        variance = float(returns.var())
        explained = 1.0 - float((returns - values).var()) / variance if variance > 0 else 0.0
        return PpoUpdate(value_loss=value_sum / count, policy_loss=policy_sum / count, entropy=entropy_sum / count,
                         approx_kl=kl_sum / count, clip_fraction=clip_sum / count, grad_norm=norm_sum / count,
                         explained_variance=explained, num_updates=self.num_updates)

    def state_dict(self) -> dict[str, Any]:
        """Everything an exact resume needs: weights, Adam moments, shuffling RNG, counter."""
        return {
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        missing = {"policy", "optimizer", "generator", "num_updates"} - set(state)
        if missing:
            raise KeyError(f"PPO state is missing {sorted(missing)}")
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.num_updates = int(state["num_updates"])
