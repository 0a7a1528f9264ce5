"""DrQ agent: shapes at both profiles, the stop-gradient, exact soft updates, equations (1)-(2)
against a per-sample loop, learning on a fixed batch, and checkpoint round trips."""

import dataclasses
import io
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from objnav.agents.augment import centre_crop
from objnav.agents.drq import (
    Actor, ActorUpdate, ConvTrunk, Critic, CriticUpdate, DrqAgent, DrqUpdate, action_to_cell, cell_to_action,
    squashed_sample,
)
from objnav.agents.drq_config import DrqConfig
from objnav.agents.replay import ReplayBatch
from objnav.config import ConfigError, from_dict
from objnav.train.drq_trainer import metric_columns
from objnav.train.metrics_log import COLUMNS

C = 3
SMALL = DrqConfig(input_size=24, crop_size=20, shift_pad=2, hidden_dim=32, feature_dim=8, first_stride=2)
# The `cpu` profile's drq block (the paper's values elsewhere); see BENCHMARKS.md.
CPU_PROFILE = dict(input_size=60, crop_size=52, first_stride=2, shift_pad=1)


# Tiny networks: one thread avoids OpenMP waits on a shared 2-core machine.
pytestmark = pytest.mark.usefixtures("one_thread")


def _batch(b: int = 8, size: int = 24, channels: int = C, seed: int = 0) -> ReplayBatch:
    g = torch.Generator().manual_seed(seed)
    maps = lambda: (torch.rand((b, channels, size, size), generator=g) > 0.7).float()  # noqa: E731
    return ReplayBatch(
        obs=maps(),
        action=torch.rand((b, 2), generator=g) * 2 - 1,
        reward=torch.randn(b, generator=g),
        next_obs=maps(),
        goal=torch.randint(0, 6, (b,), generator=g),
        next_goal=torch.randint(0, 6, (b,), generator=g),
        not_done=(torch.arange(b) % 2).float(),  # half terminal
    )


def test_shapes_at_the_cpu_profile() -> None:
    cfg = DrqConfig(**CPU_PROFILE, hidden_dim=64)
    cfg.validate()
    agent = DrqAgent(cfg, in_channels=11)
    maps = (torch.rand(2, 11, 240, 240) > 0.9).float()
    assert agent.preprocess(maps).shape == (2, 11, 60, 60)
    views = agent.augment_views(agent.preprocess(maps), 2)
    assert views.shape == (2, 2, 11, 52, 52)
    assert agent.encoder.out_dim == 32 * cfg.conv_out_size() ** 2 == 32 * 19**2
    action = agent.act(maps, torch.tensor([0, 5]), sample=True)
    assert action.shape == (2, 2) and action.abs().max() <= 1.0


def test_shapes_at_the_paper_profile() -> None:
    cfg = DrqConfig()  # 240 -> crop 208, stride 1, hidden 1024
    trunk = ConvTrunk(11, cfg)
    x = centre_crop(torch.rand(1, 11, 240, 240), cfg.crop_size)
    with torch.no_grad():
        assert trunk(x).shape == (1, 32 * 200 * 200) and trunk.out_dim == 1_280_000
    with torch.device("meta"):  # the 64M-weight FC layers, shapes only
        critic, actor = Critic(trunk.out_dim, 6, cfg), Actor(trunk.out_dim, 6, cfg)
        conv, goal, act = torch.empty(8, trunk.out_dim), torch.empty(8, 6), torch.empty(8, 2)
        q1, q2 = critic(conv, goal, act)
        mu, log_std = actor(conv, goal)
    assert q1.shape == q2.shape == (8, 1) and mu.shape == log_std.shape == (8, 2)
    assert critic.q1[0].in_features == 50 + 6 + 2 and critic.q1[2].in_features == 1024


def test_action_cell_mapping_and_its_inverse() -> None:
    rows, cols = action_to_cell(torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [-1.0, 0.999]]), 240)
    assert rows.tolist() == [0, 239, 120, 0] and cols.tolist() == [0, 239, 120, 239]
    r, c = np.meshgrid(np.arange(7), np.arange(7), indexing="ij")
    back = action_to_cell(cell_to_action(r, c, 7), 7)
    np.testing.assert_array_equal(back[0], r)
    np.testing.assert_array_equal(back[1], c)
    rt, ct = action_to_cell(cell_to_action(torch.tensor(r), torch.tensor(c), 7), 7)
    assert torch.equal(rt, torch.tensor(r)) and torch.equal(ct, torch.tensor(c))


def test_preprocess_max_pools_to_the_input_size() -> None:
    agent = DrqAgent(DrqConfig(**CPU_PROFILE, hidden_dim=16), in_channels=2)
    maps = torch.zeros(1, 2, 240, 240)
    maps[0, 1, 100, 57] = 1.0
    pooled = agent.preprocess(maps)
    assert pooled.sum() == 1.0 and pooled[0, 1, 25, 14] == 1.0  # cells of 4 x 4
    with pytest.raises(ValueError, match="policy input"):
        agent.preprocess(torch.zeros(1, 3, 240, 240))


def test_actor_gradients_never_reach_the_conv_weights() -> None:
    agent = DrqAgent(SMALL, C)
    assert not {id(p) for p in agent.encoder.parameters()} & {
        id(p) for g in agent.actor_opt.param_groups for p in g["params"]
    }
    conv_before = [p.detach().clone() for p in agent.encoder.parameters()]
    actor_before = [p.detach().clone() for p in agent.actor.parameters()]
    obs = agent.augment_views(agent.preprocess(_batch().obs), 1)[0]
    agent.update_actor(obs, _batch().goal)
    for p, before in zip(agent.encoder.parameters(), conv_before):
        assert p.grad is None or not p.grad.any()
        assert torch.equal(p, before)
    assert all(p.grad is None for p in agent.critic.parameters())  # dQ/da only
    assert any(not torch.equal(p, b) for p, b in zip(agent.actor.parameters(), actor_before))
    agent.update(_batch())  # while the critic's step does move them
    assert any(not torch.equal(p, b) for p, b in zip(agent.encoder.parameters(), conv_before))


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


@pytest.mark.parametrize("freq", [1, 2])
def test_targets_move_by_exactly_tau(freq: int) -> None:
    agent = DrqAgent(dataclasses.replace(SMALL, critic_target_update_freq=freq), C)
    agent.update(_batch(seed=1))  # online and target now differ
    parts = {
        "encoder": (agent.encoder_target, agent.encoder, SMALL.tau_enc),
        "head": (agent.critic_target.head, agent.critic.head, SMALL.tau_enc),
        "q1": (agent.critic_target.q1, agent.critic.q1, SMALL.tau_q),
        "q2": (agent.critic_target.q2, agent.critic.q2, SMALL.tau_q),
    }
    before = {name: _params(target) for name, (target, _, _) in parts.items()}
    b = _batch(seed=2)
    obs, nxt = agent.augment_views(b.obs, 2), agent.augment_views(b.next_obs, 2)
    agent.update_critic(obs, b.action, b.reward, 0.99 * b.not_done, nxt, b.goal, b.next_goal)
    moved = agent.critic_updates % freq == 0
    for name, (target, online, tau) in parts.items():
        for old, new_t, new_o in zip(before[name], target.parameters(), online.parameters()):
            expected = (1 - tau) * old + tau * new_o if moved else old
            torch.testing.assert_close(new_t.detach(), expected, rtol=1e-6, atol=1e-7, msg=name)


def test_equations_1_and_2_equal_a_per_sample_loop() -> None:
    k, m, b = 2, 2, 4
    agent = DrqAgent(SMALL, C)
    agent.update(_batch(seed=3))  # so that target and online networks differ
    g = torch.Generator().manual_seed(4)
    views = lambda n: (torch.rand((n, b, C, 20, 20), generator=g) > 0.7).float()  # noqa: E731
    obs, nxt = views(m), views(k)
    action = torch.rand((b, 2), generator=g) * 2 - 1
    reward, discount = torch.randn(b, generator=g), torch.tensor([0.99, 0.0, 0.99, 0.99])
    goal, next_goal = torch.tensor([0, 1, 2, 5]), torch.tensor([0, 1, 2, 4])
    state = agent.generator.get_state()
    noise = torch.randn((k * b, 2), generator=torch.Generator().set_state(state))  # documented draw
    alpha = agent.alpha.item()
    y = torch.zeros(b)
    with torch.no_grad():
        for i in range(b):
            onehot = F.one_hot(next_goal[i : i + 1], 6).float()
            values = []
            for j in range(k):
                x = nxt[j, i : i + 1]
                mu, log_std = agent.actor(agent.encoder(x), onehot)
                u = mu + log_std.exp() * noise[j * b + i]
                a = torch.tanh(u)
                log_pi = Normal(mu, log_std.exp()).log_prob(u).sum() - torch.log(1 - a.pow(2)).sum()
                q1, q2 = agent.critic_target(agent.encoder_target(x), onehot, a)
                values.append(torch.min(q1, q2).item() - alpha * log_pi.item())
            y[i] = reward[i] + discount[i] * sum(values) / k
        loss = 0.0
        for i in range(b):
            onehot = F.one_hot(goal[i : i + 1], 6).float()
            for j in range(m):
                q1, q2 = agent.critic(agent.encoder(obs[j, i : i + 1]), onehot, action[i : i + 1])
                loss += (q1.item() - y[i].item()) ** 2 + (q2.item() - y[i].item()) ** 2
        loss /= b * m
    target = agent.compute_target(nxt, reward, discount, next_goal)
    torch.testing.assert_close(target.view(-1), y, rtol=1e-5, atol=1e-5)
    agent.generator.set_state(state)
    report = agent.update_critic(obs, action, reward, discount, nxt, goal, next_goal)
    assert report.loss == pytest.approx(loss, rel=1e-5)
    assert report.target == pytest.approx(y.mean().item(), rel=1e-5, abs=1e-5)


def test_squashed_gaussian_log_prob_and_log_std_bounds() -> None:
    mu, log_std = torch.tensor([[0.3, -1.2]]), torch.tensor([[-0.5, 0.2]])
    noise = torch.tensor([[0.7, -0.4]])
    action, log_prob = squashed_sample(mu, log_std, noise)
    ref = TransformedDistribution(Normal(mu, log_std.exp()), [TanhTransform()])
    torch.testing.assert_close(log_prob.view(()), ref.log_prob(action).sum(), rtol=1e-5, atol=1e-5)
    actor = Actor(16, 6, DrqConfig(hidden_dim=8, feature_dim=4))
    with torch.no_grad():
        actor.policy[-1].bias.copy_(torch.tensor([0.0, 0.0, 1e4, -1e4]))
        _, bounded = actor(torch.zeros(1, 16), torch.zeros(1, 6))
    assert bounded.tolist() == [[2.0, -20.0]]


def test_temperature_starts_at_0_1_with_target_entropy_minus_2() -> None:
    agent = DrqAgent(SMALL, C)
    assert agent.alpha.item() == pytest.approx(0.1) and agent.target_entropy == -2.0
    assert agent.alpha_opt.param_groups[0]["params"] == [agent.log_alpha]


def test_critic_loss_falls_on_a_fixed_batch() -> None:
    agent = DrqAgent(dataclasses.replace(SMALL, hidden_dim=64), C)
    batch = _batch(seed=5)
    losses = [agent.update(batch).critic.loss for _ in range(50)]
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses


def test_checkpoint_round_trip_gives_identical_next_actions_and_updates() -> None:
    a = DrqAgent(SMALL, C, seed=0)
    for s in range(3):
        a.update(_batch(seed=s))
    buffer = io.BytesIO()
    torch.save(a.state_dict(), buffer)
    b = DrqAgent(SMALL, C, seed=123)
    b.load_state_dict(torch.load(io.BytesIO(buffer.getvalue())))
    obs, goal = _batch(seed=9).obs, torch.arange(8) % 6
    assert torch.equal(a.act(obs, goal, sample=True), b.act(obs, goal, sample=True))
    assert a.update(_batch(seed=10)) == b.update(_batch(seed=10))
    assert torch.equal(a.act(obs, goal, sample=False), b.act(obs, goal, sample=False))
    with pytest.raises(ValueError, match="channels"):
        DrqAgent(SMALL, C + 1).load_state_dict(a.state_dict())


def test_same_seed_same_agent_and_reward_shaping() -> None:
    a, b = DrqAgent(SMALL, C, seed=7), DrqAgent(SMALL, C, seed=7)
    obs, goal = _batch().obs, torch.zeros(8, dtype=torch.long)
    assert torch.equal(a.act(obs, goal, True), b.act(obs, goal, True))
    shaped = DrqAgent(dataclasses.replace(SMALL, reward_scale=10.0, reward_clip=1.0), C)
    assert shaped.shape_reward(torch.tensor([0.05, -0.5, 0.2])).tolist() == pytest.approx([0.5, -1.0, 1.0])
    r = a.random_action(1000)
    assert r.min() >= -1 and r.max() <= 1 and math.isclose(r.mean().item(), 0.0, abs_tol=0.1)


def test_config_is_strict_and_validated() -> None:
    assert from_dict(DrqConfig, {"first_stride": 2, "reward_clip": None}).first_stride == 2
    with pytest.raises(ConfigError, match="drq.lr"):
        from_dict(DrqConfig, {"lr": 0.1}, prefix="drq")
    with pytest.raises(ConfigError, match="augmentation"):
        from_dict(DrqConfig, {"augmentation": "blur"})
    with pytest.raises(ConfigError, match="crop_size"):
        from_dict(DrqConfig, {"crop_size": 250})


SHAPED = dataclasses.replace(SMALL, reward_scale=10.0, reward_clip=1.0)
TERMINAL_REWARDS = (0.05, -0.5, 0.2, 0.3)
SHAPED_TARGET_MEAN = 0.375  # 10 r clipped to [-1, 1]: 0.5, -1, 1, 1 -> 1.5 / 4
RAW_REWARD_MEAN = 0.0125  # (0.05 - 0.5 + 0.2 + 0.3) / 4


def test_terminal_targets_are_the_shaped_reward_whatever_the_weights() -> None:
    """not_done = 0 zeroes gamma * not_done, so update()'s critic target is the shaped reward
    alone, before and after the weights move; not_done = 1 adds the bootstrapped soft value."""
    agent = DrqAgent(SHAPED, C)
    b = len(TERMINAL_REWARDS)
    terminal = dataclasses.replace(
        _batch(b=b, seed=11), reward=torch.tensor(TERMINAL_REWARDS), not_done=torch.zeros(b)
    )
    for _ in range(3):  # each update moves critic, actor and targets; the target stays put
        report = agent.update(terminal)
        assert report.critic.target == pytest.approx(SHAPED_TARGET_MEAN, abs=1e-6)  # 1.5 / 4
        assert report.batch_reward == pytest.approx(RAW_REWARD_MEAN, abs=1e-7)  # unshaped mean
    ongoing = agent.update(dataclasses.replace(terminal, not_done=torch.ones(b)))
    assert abs(ongoing.critic.target - SHAPED_TARGET_MEAN) > 1e-3


def test_actor_steps_only_every_actor_update_freq_critic_steps() -> None:
    """update() counts critic steps: with actor_update_freq 2 the first (1 % 2 != 0) leaves the
    actor and the temperature alone, the second (2 % 2 == 0) steps both."""
    agent = DrqAgent(dataclasses.replace(SMALL, actor_update_freq=2), C)
    actor_before, log_alpha_before = _params(agent.actor), agent.log_alpha.item()
    first = agent.update(_batch(seed=1))
    assert first.actor is None  # no actor step, so no actor or temperature numbers
    assert (agent.critic_updates, agent.actor_updates) == (1, 0)
    assert all(torch.equal(p, q) for p, q in zip(agent.actor.parameters(), actor_before))
    assert agent.log_alpha.item() == log_alpha_before
    second = agent.update(_batch(seed=2))
    assert second.actor is not None and second.actor.alpha == agent.alpha.item()
    assert (agent.critic_updates, agent.actor_updates) == (2, 1)
    assert any(not torch.equal(p, q) for p, q in zip(agent.actor.parameters(), actor_before))
    assert agent.log_alpha.item() != log_alpha_before


def test_actor_and_temperature_losses_equal_a_per_sample_loop() -> None:
    """SAC's losses on a fresh agent, recomputed sample by sample in float64 with the agent's
    own noise draw: J_pi = mean(alpha log pi - min(Q1, Q2)), J_alpha = alpha (H - target
    entropy) with H = -mean(log pi); Adam's first step moves log alpha by -lr sign(dJ_alpha)."""
    agent = DrqAgent(SMALL, C)
    b = 4
    g = torch.Generator().manual_seed(6)
    obs = (torch.rand((b, C, 20, 20), generator=g) > 0.7).float()
    goal = torch.tensor([0, 1, 3, 5])
    noise = torch.randn((b, 2), generator=torch.Generator().set_state(agent.generator.get_state()))
    alpha, log_alpha = agent.alpha.item(), agent.log_alpha.item()
    log_pis, terms = [], []
    with torch.no_grad():
        for i in range(b):
            onehot = F.one_hot(goal[i : i + 1], 6).float()
            conv = agent.encoder(obs[i : i + 1])
            mu, log_std = (t.double() for t in agent.actor(conv, onehot))
            u = mu + log_std.exp() * noise[i].double()
            a = torch.tanh(u)
            log_pi = (Normal(mu, log_std.exp()).log_prob(u).sum() - torch.log(1 - a.pow(2)).sum()).item()
            q1, q2 = agent.critic(conv, onehot, a.float())
            log_pis.append(log_pi)
            terms.append(alpha * log_pi - min(q1.item(), q2.item()))
    entropy = -sum(log_pis) / b
    assert abs(entropy - agent.target_entropy) > 0.1  # the sign of dJ_alpha is well defined
    report = agent.update_actor(obs, goal)
    assert report.loss == pytest.approx(sum(terms) / b, rel=1e-5, abs=1e-5)  # mean over the loop
    assert report.entropy == pytest.approx(entropy, rel=1e-5)  # -mean log pi of the loop
    # J_alpha = 0.1 * (H - (-2)); dJ_alpha/dlog alpha = alpha (H + 2) = J_alpha itself
    alpha_loss = alpha * (entropy - agent.target_entropy)
    assert report.alpha_loss == pytest.approx(alpha_loss, rel=1e-5)
    step = -SMALL.lr_alpha * math.copysign(1.0, alpha_loss)  # Adam's first step: lr |g| / (|g| + 1e-8)
    assert agent.log_alpha.item() - log_alpha == pytest.approx(step, rel=1e-3)
    assert report.alpha == pytest.approx(alpha * math.exp(step), rel=1e-5)  # reported after the step


def test_the_trainer_logs_an_update_field_by_field() -> None:
    """metrics.csv's DrQ columns of one update: critic_q is Q_1's mean; the actor's columns only
    when the update stepped the actor; alpha_loss, Q_2, y and the batch reward are not logged."""
    critic = CriticUpdate(loss=1.0, q1=2.0, q2=3.0, target=4.0)
    actor = ActorUpdate(loss=5.0, entropy=6.0, alpha_loss=7.0, alpha=0.125)
    critic_only = {"critic_loss": 1.0, "critic_q": 2.0}
    assert metric_columns(DrqUpdate(batch_reward=0.5, critic=critic, actor=None)) == critic_only
    both = metric_columns(DrqUpdate(batch_reward=0.5, critic=critic, actor=actor))
    assert both == {**critic_only, "actor_loss": 5.0, "alpha": 0.125, "actor_entropy": 6.0}
    assert set(both) <= set(COLUMNS)
