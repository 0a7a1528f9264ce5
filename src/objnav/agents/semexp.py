"""SemExp's global (long-term goal) policy as a plain torch module.

Chaplot et al. 2020 ("Goal-Oriented Semantic Exploration") choose a long-term goal on
the local map every 25 steps with a PPO-trained actor-critic. The network reads the map
channels (B, C_in, S, S), the agent's heading (72 bins of 5 degrees -> embedding 8) and
the goal category (-> embedding 8):

    [AdaptiveMaxPool to input_size] MaxPool2 Conv32 ReLU MaxPool2 Conv64 ReLU MaxPool2
    Conv128 ReLU MaxPool2 Conv64 ReLU Conv32 ReLU Flatten
    concat(embeddings) -> FC hidden_size ReLU -> FC feature_size ReLU -> critic | actor

Action convention (as SemExp): the actor is a diagonal Gaussian over an *unbounded*
2-D action u; PPO stores and scores u itself (log-probs are of u, no Jacobian needed).
The map position is sigmoid(u) in (0, 1)^2, component 0 along the map's first axis
(rows), component 1 along the second (columns); :func:`action_to_cell` turns u into an
integer cell of a ``size`` x ``size`` window.
"""

from __future__ import annotations

import math
import time

import torch
from torch import nn

from objnav.agents.semexp_config import ORIENTATION_BINS, SemExpConfig

CONV_CHANNELS = (32, 64, 128, 64, 32)
POOL_BEFORE = (True, True, True, True, False)  # a 2x max-pool precedes each of the first four
KERNEL = 3
PADDING = 1
POOL = 2
ACTION_DIM = 2
LOG_2PI = math.log(2.0 * math.pi)
DEGREES_PER_TURN = 360.0
# Orthogonal init gains: ReLU layers, value head, and a near-zero actor mean so that the
# first goals are centred with the full spread of the initial std.
RELU_GAIN = math.sqrt(2.0)
CRITIC_GAIN = 1.0
ACTOR_GAIN = 0.01


def conv_output_side(input_size: int) -> int:
    """Spatial side after the conv stack (each pool floors, as ``nn.MaxPool2d`` does)."""
    side = input_size
    for pool in POOL_BEFORE:
        if pool:
            side //= POOL
    return side


def orientation_bin(heading_rad: torch.Tensor, bins: int = ORIENTATION_BINS) -> torch.Tensor:
    """Heading (radians, CCW from +x) -> bin index in [0, bins).

    Bins are *centred* on multiples of 5 degrees (bin k covers [5k - 2.5, 5k + 2.5)), not
    floored as in SemExp: 30-degree turns land on bin centres, so float noise in a pose
    (5 deg stored as 4.99999) cannot flip the bin.
    """
    degrees = torch.rad2deg(torch.as_tensor(heading_rad, dtype=torch.float64))
    return torch.remainder(torch.round(degrees * bins / DEGREES_PER_TURN).long(), bins)


def action_to_unit(action: torch.Tensor) -> torch.Tensor:
    """Raw Gaussian action -> position in (0, 1)^2 (SemExp's sigmoid)."""
    return torch.sigmoid(torch.as_tensor(action))


def action_to_cell(action: torch.Tensor, size: int) -> torch.Tensor:
    """Raw action (..., 2) -> integer (row, col) cell of a ``size`` x ``size`` window."""
    cell = torch.floor(action_to_unit(action) * size).long()
    return cell.clamp(0, size - 1)


def cell_to_action(cell: torch.Tensor, size: int) -> torch.Tensor:
    """Inverse of :func:`action_to_cell` at the cell centre (e.g. to seed random goals)."""
    unit = (torch.as_tensor(cell, dtype=torch.float32) + 0.5) / size
    return torch.logit(unit)


def diag_gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(action; mean, diag(exp(log_std))^2), summed over the last axis."""
    z = (action - mean) * torch.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * LOG_2PI).sum(-1)


def diag_gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian (independent of the mean), summed over the last axis."""
    return (0.5 + 0.5 * LOG_2PI + log_std).sum(-1)


def _init_layer(layer: nn.Module, gain: float) -> nn.Module:
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


class SemExpPolicy(nn.Module):
    """Actor-critic over the semantic map; see the module docstring for the layout."""

    def __init__(self, in_channels: int, cfg: SemExpConfig | None = None) -> None:
        super().__init__()
        cfg = cfg or SemExpConfig()
        cfg.validate()
        if in_channels <= 0:
            raise ValueError(f"in_channels must be positive, got {in_channels}")
        self.in_channels = in_channels
        self.input_size = cfg.input_size
        self.orientation_bins = cfg.orientation_bins
        self.num_goals = cfg.num_goals
        layers: list[nn.Module] = []
        channels = in_channels
        for out, pool in zip(CONV_CHANNELS, POOL_BEFORE):
            if pool:
                layers.append(nn.MaxPool2d(POOL))
            layers += [_init_layer(nn.Conv2d(channels, out, KERNEL, padding=PADDING), RELU_GAIN), nn.ReLU()]
            channels = out
        layers.append(nn.Flatten())
        self.conv = nn.Sequential(*layers)
        side = conv_output_side(cfg.input_size)
        self.flat_size = channels * side * side
        self.orientation_emb = nn.Embedding(cfg.orientation_bins, cfg.orientation_embedding_dim)
        self.goal_emb = nn.Embedding(cfg.num_goals, cfg.goal_embedding_dim)
        fc_in = self.flat_size + cfg.orientation_embedding_dim + cfg.goal_embedding_dim
        self.fc = nn.Sequential(
            _init_layer(nn.Linear(fc_in, cfg.hidden_size), RELU_GAIN),
            nn.ReLU(),
            _init_layer(nn.Linear(cfg.hidden_size, cfg.feature_size), RELU_GAIN),
            nn.ReLU(),
        )
        self.critic = _init_layer(nn.Linear(cfg.feature_size, 1), CRITIC_GAIN)
        self.actor_mean = _init_layer(nn.Linear(cfg.feature_size, ACTION_DIM), ACTOR_GAIN)
        self.log_std = nn.Parameter(torch.full((ACTION_DIM,), float(cfg.log_std_init)))

    def downscale(self, obs: torch.Tensor) -> torch.Tensor:
        """Reduce a (B, C, S, S) map to ``input_size`` by adaptive max pooling (no-op if equal)."""
        if obs.dim() != 4 or obs.shape[1] != self.in_channels:
            raise ValueError(f"map must be (B, {self.in_channels}, S, S), got {tuple(obs.shape)}")
        if not obs.is_floating_point():
            raise ValueError(f"map must be floating point in [0, 1], got {obs.dtype} (decode stored maps first)")
        height, width = obs.shape[-2:]
        if min(height, width) < self.input_size:
            raise ValueError(
                f"map {height}x{width} is smaller than semexp.input_size={self.input_size}"
            )
        if height == width == self.input_size:
            return obs
        return nn.functional.adaptive_max_pool2d(obs, self.input_size)

    def _check_extras(self, orientation: torch.Tensor, goal: torch.Tensor, batch: int) -> None:
        for name, value, high in (("orientation", orientation, self.orientation_bins), ("goal", goal, self.num_goals)):
            if value.shape != (batch,) or value.dtype != torch.long:
                raise ValueError(f"{name} must be a long tensor of shape ({batch},), got {value.dtype} {tuple(value.shape)}")
            if batch and (int(value.min()) < 0 or int(value.max()) >= high):
                raise ValueError(f"{name} indices must lie in [0, {high}), got {value.tolist()}")

    def forward(self, obs: torch.Tensor, orientation: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(value (B,), actor mean (B, 2)) for maps, heading bins and goal indices."""
        x = self.downscale(obs)
        self._check_extras(orientation, goal, x.shape[0])
        features = torch.cat([self.conv(x), self.orientation_emb(orientation), self.goal_emb(goal)], dim=1)
        features = self.fc(features)
        return self.critic(features).squeeze(-1), self.actor_mean(features)

    def act(
        self,
        obs: torch.Tensor,
        orientation: torch.Tensor,
        goal: torch.Tensor,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample (or take the mean of) the goal Gaussian: (value, raw action (B, 2), log-prob)."""
        value, mean = self(obs, orientation, goal)
        log_std = self.log_std.expand_as(mean)
        if deterministic:
            action = mean
        else:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
            action = mean + noise * torch.exp(log_std)
        return value, action, diag_gaussian_log_prob(action, mean, log_std)

    def evaluate_actions(
        self, obs: torch.Tensor, orientation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(value (B,), log-prob of ``action`` (B,), entropy (B,)) for the PPO loss."""
        value, mean = self(obs, orientation, goal)
        log_std = self.log_std.expand_as(mean)
        return value, diag_gaussian_log_prob(action, mean, log_std), diag_gaussian_entropy(log_std)

    def get_value(self, obs: torch.Tensor, orientation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Critic only, for bootstrapping the last step of a rollout."""
        return self(obs, orientation, goal)[0]


def measure_update_ms(
    in_channels: int,
    map_size: int,
    cfg: SemExpConfig,
    num_envs: int,
    store_downscaled: bool = False,
    repeats: int = 3,
    seed: int = 0,
) -> tuple[float, float]:
    """Fastest (wall ms, process-CPU ms) of ``repeats`` PPO updates on a random full rollout.

    A benchmark, not a test. The minimum is the least disturbed by other processes on a
    shared machine; the CPU time shows how much of the wall time was this process's.

    ``store_downscaled`` keeps ``policy.downscale(map)`` in the rollout instead of the full
    map, so the adaptive pooling runs once per decision rather than once per epoch.
    """
    from objnav.agents.ppo import PPO, RolloutStorage

    gen = torch.Generator().manual_seed(seed)
    policy = SemExpPolicy(in_channels, cfg)
    ppo = PPO(policy, cfg, seed=seed)
    side = cfg.input_size if store_downscaled else map_size
    storage = RolloutStorage(cfg.num_steps, num_envs, (in_channels, side, side), obs_dtype=cfg.obs_dtype)
    shape = (num_envs, in_channels, map_size, map_size)

    def random_map() -> torch.Tensor:
        full = (torch.rand(shape, generator=gen) > 0.8).float()
        return policy.downscale(full) if store_downscaled else full

    storage.set_initial(random_map(), torch.zeros(num_envs, dtype=torch.long), torch.zeros(num_envs, dtype=torch.long))
    with torch.no_grad():
        for _ in range(cfg.num_steps):
            obs = random_map()
            orient = torch.randint(cfg.orientation_bins, (num_envs,), generator=gen)
            goal = torch.randint(cfg.num_goals, (num_envs,), generator=gen)
            value, action, log_prob = policy.act(obs, orient, goal, generator=gen)
            storage.insert(obs, orient, goal, action, log_prob, value, torch.randn(num_envs, generator=gen),
                           torch.ones(num_envs))
        next_value = policy.get_value(obs, orient, goal)
    storage.compute_returns(next_value, cfg.gamma, cfg.gae_lambda, cfg.use_gae)
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        ppo.update(storage)
        walls.append((time.perf_counter() - wall) * 1000.0)
        cpus.append((time.process_time() - cpu) * 1000.0)
    return min(walls), min(cpus)


if __name__ == "__main__":
    # python -m objnav.agents.semexp : ms per PPO update (4 epochs, 20 steps x N envs).
    BENCH_THREADS = 2
    BENCH_CHANNELS = 14  # 8 SemExp map channels + 6 goal categories
    BENCH_MAP = 240
    torch.set_num_threads(BENCH_THREADS)
    CASES = ((96, True, 4), (120, True, 2), (120, True, 4), (120, False, 4), (240, False, 2), (240, False, 4))
    for size, stored, envs in CASES:
        config = SemExpConfig(input_size=size, num_minibatches=1)
        wall_ms, cpu_ms = measure_update_ms(BENCH_CHANNELS, BENCH_MAP, config, envs, store_downscaled=stored)
        print(f"input_size={size} map={BENCH_MAP} stored={'downscaled' if stored else 'full'} envs={envs} "
              f"minibatches=1: {wall_ms:.0f} ms/update wall, {cpu_ms:.0f} ms CPU")
