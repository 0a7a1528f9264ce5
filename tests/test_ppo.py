"""PPO pieces against hand-computed numbers: clipped objective, value loss, returns/GAE,
gradient clipping, storage encoding, learning direction and exact resume."""

import io

import numpy as np
import pytest
import torch

from objnav.agents.ppo import (
    ADVANTAGE_EPS,
    PPO,
    PpoUpdate,
    RolloutStorage,
    clipped_policy_loss,
    decode_obs,
    encode_obs,
    value_loss,
)
from objnav.agents.semexp import SemExpPolicy
from objnav.agents.semexp_config import SemExpConfig
from objnav.config import ConfigError, from_dict
from objnav.train.metrics_log import COLUMNS
from objnav.train.ppo_trainer import metric_columns

SMALL = 16  # smallest map the four 2x pools accept
CHANNELS = 3


def small_policy(seed: int = 0, **overrides: object) -> tuple[SemExpPolicy, SemExpConfig]:
    cfg = SemExpConfig(input_size=SMALL, **overrides)  # type: ignore[arg-type]
    torch.manual_seed(seed)
    return SemExpPolicy(CHANNELS, cfg), cfg


def fill_rollout(policy: SemExpPolicy, storage: RolloutStorage, gen: torch.Generator) -> None:
    """A rollout of random binary maps with random rewards and an occasional episode end."""
    shape = (storage.num_envs, *storage.obs_shape)
    zeros = torch.zeros(storage.num_envs, dtype=torch.long)
    storage.set_initial((torch.rand(shape, generator=gen) > 0.7).float(), zeros, zeros)
    with torch.no_grad():
        for t in range(storage.num_steps):
            obs = decode_obs(storage.obs[t])
            value, action, log_prob = policy.act(obs, storage.orientations[t], storage.goals[t], generator=gen)
            nxt = (torch.rand(shape, generator=gen) > 0.7).float()
            orient = torch.randint(72, (storage.num_envs,), generator=gen)
            goal = torch.randint(6, (storage.num_envs,), generator=gen)
            mask = (torch.rand(storage.num_envs, generator=gen) > 0.2).float()
            storage.insert(nxt, orient, goal, action, log_prob, value, torch.randn(storage.num_envs, generator=gen), mask)
        last = storage.num_steps
        next_value = policy.get_value(decode_obs(storage.obs[last]), storage.orientations[last], storage.goals[last])
    storage.compute_returns(next_value, 0.99, 0.95, use_gae=True)


def test_clipped_objective_on_hand_batch() -> None:
    ratios = torch.tensor([1.5, 0.5, 1.5, 0.5, 1.1])
    adv = torch.tensor([2.0, 2.0, -1.0, -1.0, 1.0])
    # min(r A, clip(r, 0.8, 1.2) A): 2.4, 1.0, -1.5, -0.8, 1.1 -> mean 0.44
    old = torch.zeros(5)
    log_probs = torch.log(ratios).requires_grad_(True)
    loss = clipped_policy_loss(log_probs, old, adv, clip=0.2)
    assert loss.item() == pytest.approx(-0.44, abs=1e-6)
    loss.backward()
    # Clipped terms (r=1.5 with A>0, r=0.5 with A<0) carry no gradient; others -r A / n.
    expected = torch.tensor([0.0, -0.5 * 2 / 5, -1.5 * -1 / 5, 0.0, -1.1 / 5])
    assert torch.allclose(log_probs.grad, expected, atol=1e-6)


def test_value_loss_clipped_and_plain_by_hand() -> None:
    values, old, returns = torch.tensor([1.5, 0.0]), torch.tensor([1.0, 1.0]), torch.tensor([2.0, 0.0])
    # clipped predictions 1.2 and 0.8: max(0.25, 0.64) and max(0, 0.64) -> 0.5 * 0.64
    assert value_loss(values, old, returns, 0.2, clipped=True).item() == pytest.approx(0.32)
    assert value_loss(values, old, returns, 0.2, clipped=False).item() == pytest.approx(0.0625)


def three_step_storage() -> RolloutStorage:
    """One env, rewards 1, 2, 3, values 0.5, 1, 2; the episode ends during step 1."""
    storage = RolloutStorage(3, 1, (1, 2, 2), obs_dtype="float32")
    zero = torch.zeros(1, dtype=torch.long)
    storage.set_initial(torch.zeros(1, 1, 2, 2), zero, zero)
    for reward, value, mask in ((1.0, 0.5, 1.0), (2.0, 1.0, 0.0), (3.0, 2.0, 1.0)):
        storage.insert(torch.zeros(1, 1, 2, 2), zero, zero, torch.zeros(1, 2), torch.zeros(1),
                       torch.tensor([value]), torch.tensor([reward]), torch.tensor([mask]))
    return storage


def test_gae_on_three_steps_with_terminal_by_hand() -> None:
    storage = three_step_storage()
    storage.compute_returns(torch.tensor([4.0]), gamma=0.9, gae_lambda=0.8, use_gae=True)
    # d2 = 3 + .9*4 - 2 = 4.6; d1 = 2 - 1 = 1 (terminal); d0 = 1 + .9*1 - .5 = 1.4
    # A2 = 4.6, A1 = 1.0, A0 = 1.4 + .9*.8*1.0 = 2.12; targets A + V
    assert torch.allclose(storage.returns[:, 0], torch.tensor([2.62, 2.0, 6.6, 4.0]))
    assert torch.allclose(storage.advantages(normalize=False)[:, 0], torch.tensor([2.12, 1.0, 4.6]))


def test_discounted_returns_on_three_steps_with_terminal_by_hand() -> None:
    storage = three_step_storage()
    storage.compute_returns(torch.tensor([4.0]), gamma=0.9, gae_lambda=0.8, use_gae=False)
    # R3 = 4; R2 = 3 + .9*4 = 6.6; R1 = 2 (terminal, no bootstrap); R0 = 1 + .9*2 = 2.8
    assert torch.allclose(storage.returns[:, 0], torch.tensor([2.8, 2.0, 6.6, 4.0]))


def test_normalised_advantages_on_three_steps_by_hand() -> None:
    """Standardised with torch's default (unbiased, n - 1) std plus ADVANTAGE_EPS, as SemExp."""
    storage = three_step_storage()
    storage.compute_returns(torch.tensor([4.0]), gamma=0.9, gae_lambda=0.8, use_gae=True)
    raw = np.array([2.12, 1.0, 4.6])  # A0, A1, A2 of the GAE test above
    # mean 7.72 / 3 = 2.57333; std sqrt((0.45333^2 + 1.57333^2 + 2.02667^2) / 2) = 1.84232
    expected = (raw - raw.mean()) / (raw.std(ddof=1) + ADVANTAGE_EPS)
    # (A - 2.57333) / (1.84232 + 1e-5): the reviewer's hand values
    assert expected == pytest.approx([-0.24607, -0.85399, 1.10006], abs=1e-5)
    normalised = storage.advantages(normalize=True)[:, 0]
    assert normalised.tolist() == pytest.approx(expected.tolist(), abs=1e-6)


@pytest.mark.parametrize("use_gae", [True, False])
def test_better_than_expected_reward_gives_positive_advantage(use_gae: bool) -> None:
    storage = RolloutStorage(1, 2, (1, 2, 2), obs_dtype="float32")
    zero = torch.zeros(2, dtype=torch.long)
    storage.set_initial(torch.zeros(2, 1, 2, 2), zero, zero)
    # Both envs expected 1.0; env 0 earned 3, env 1 earned -1; both episodes ended.
    storage.insert(torch.zeros(2, 1, 2, 2), zero, zero, torch.zeros(2, 2), torch.zeros(2),
                   torch.tensor([1.0, 1.0]), torch.tensor([3.0, -1.0]), torch.zeros(2))
    storage.compute_returns(torch.tensor([10.0, 10.0]), 0.99, 0.95, use_gae)
    assert torch.allclose(storage.advantages(normalize=False)[0], torch.tensor([2.0, -2.0]))


def test_gradient_clipping_bounds_total_norm() -> None:
    policy, cfg = small_policy()
    ppo = PPO(policy, cfg)
    obs = torch.rand(4, CHANNELS, SMALL, SMALL)
    idx = torch.arange(4)
    value, mean = policy(obs, idx, idx)
    loss = 1e3 * (value.pow(2).sum() + mean.pow(2).sum() + policy.log_std.sum())
    unclipped = torch.autograd.grad(loss, ppo.params, retain_graph=True, allow_unused=True)
    unclipped = [torch.zeros_like(p) if g is None else g for g, p in zip(unclipped, ppo.params)]
    expected_norm = torch.linalg.vector_norm(torch.stack([g.norm() for g in unclipped])).item()
    reported = ppo.apply_gradients(loss)
    assert reported == pytest.approx(expected_norm, rel=1e-5) and reported > 10 * cfg.max_grad_norm
    grads = [torch.zeros_like(p) if p.grad is None else p.grad for p in ppo.params]
    total = torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])).item()
    assert total == pytest.approx(cfg.max_grad_norm, rel=1e-4)
    scale = cfg.max_grad_norm / expected_norm
    assert all(torch.allclose(g, u * scale, rtol=1e-4, atol=1e-9) for g, u in zip(grads, unclipped))


def test_updates_raise_probability_of_high_advantage_action() -> None:
    policy, cfg = small_policy(lr=1e-3, entropy_coef=0.0, num_minibatches=1, use_gae=False)
    ppo = PPO(policy, cfg)
    steps, envs = 4, 2
    good, bad = torch.tensor([1.0, 1.0]), torch.tensor([-1.0, -1.0])
    obs = torch.zeros(envs, CHANNELS, SMALL, SMALL)
    obs[:, 0, 4:8, 4:8] = 1.0
    idx = torch.zeros(envs, dtype=torch.long)
    actions = torch.stack([good, bad])

    def log_probs() -> torch.Tensor:
        with torch.no_grad():
            return policy.evaluate_actions(obs, idx, idx, actions)[1]

    before = log_probs()
    storage = RolloutStorage(steps, envs, (CHANNELS, SMALL, SMALL))
    for _ in range(3):
        storage.set_initial(obs, idx, idx)
        with torch.no_grad():
            values = policy.get_value(obs, idx, idx)
            lp = log_probs()
        for _ in range(steps):  # env 0 always takes the good goal (reward 1), env 1 the bad (0)
            storage.insert(obs, idx, idx, actions, lp, values, torch.tensor([1.0, 0.0]), torch.zeros(envs))
        storage.compute_returns(values, cfg.gamma, cfg.gae_lambda, cfg.use_gae)
        ppo.update(storage)
        storage.after_update()
    after = log_probs()
    assert after[0] > before[0] + 0.05
    assert after[0] - after[1] > before[0] - before[1] + 0.1


TIED_STEPS, TIED_ENVS = 2, 2
TIED_VALUE = 0.25  # stored value; a power of two so that reward - value is exact
ENTROPY_STEP_LR = 1e-3
ENTROPY_STEP_COEF = 0.1
ENTROPY_STEP_EPOCHS = 4


def one_decision_rollout(policy: SemExpPolicy, advantage: float) -> RolloutStorage:
    """Every decision ends its episode (mask 0) with reward = value + ``advantage``, so every
    plain-return advantage is exactly ``advantage``."""
    storage = RolloutStorage(TIED_STEPS, TIED_ENVS, (CHANNELS, SMALL, SMALL), obs_dtype="float32")
    gen = torch.Generator().manual_seed(3)
    shape, ids = (TIED_ENVS, CHANNELS, SMALL, SMALL), torch.zeros(TIED_ENVS, dtype=torch.long)
    storage.set_initial(torch.rand(shape, generator=gen), ids, ids)
    value = torch.full((TIED_ENVS,), TIED_VALUE)
    with torch.no_grad():
        for t in range(TIED_STEPS):
            _, action, log_prob = policy.act(decode_obs(storage.obs[t]), ids, ids, generator=gen)
            storage.insert(torch.rand(shape, generator=gen), ids, ids, action, log_prob, value,
                           value + advantage, torch.zeros(TIED_ENVS))
    storage.compute_returns(torch.zeros(TIED_ENVS), 0.99, 0.95, use_gae=False)
    return storage


@pytest.mark.parametrize(("advantage", "normalize"), [(0.0, False), (1.0, True)])
def test_entropy_bonus_alone_raises_log_std_by_lr_per_step(advantage: float, normalize: bool) -> None:
    """With every advantage 0 (raw, or a constant standardised to 0) and no value loss, the only
    gradient is d(-entropy_coef * entropy)/dlog_std = -entropy_coef per dimension (entropy =
    sum(log_std) + const): Adam then raises log_std by lr per step. A flipped sign lowers it,
    an ignored coefficient or an unnormalised advantage moves it by another amount."""
    policy, cfg = small_policy(lr=ENTROPY_STEP_LR, entropy_coef=ENTROPY_STEP_COEF, value_loss_coef=0.0,
                               ppo_epochs=ENTROPY_STEP_EPOCHS, num_minibatches=1, use_gae=False,
                               normalize_advantages=normalize)
    storage = one_decision_rollout(policy, advantage)
    assert torch.equal(storage.advantages(normalize=False), torch.full((TIED_STEPS, TIED_ENVS), advantage))
    start = policy.log_std.detach().clone()
    report = PPO(policy, cfg).update(storage)
    # |grad| = 0.1 * sqrt(2) < max_grad_norm 0.5: no clipping; Adam's step on a constant
    # gradient g is lr * |g| / (|g| + adam_eps) = 1e-3 * 0.1 / (0.1 + 1e-5), 4 steps.
    step = cfg.lr * ENTROPY_STEP_COEF / (ENTROPY_STEP_COEF + cfg.adam_eps)
    assert report.grad_norm == pytest.approx(ENTROPY_STEP_COEF * 2**0.5, rel=1e-5)
    assert report.policy_loss == 0.0
    assert report.num_updates == 1
    assert report.explained_variance == 0.0  # every return is value + advantage, a constant: Var(R) = 0
    moved = (policy.log_std.detach() - start).tolist()
    assert moved == pytest.approx([ENTROPY_STEP_EPOCHS * step] * 2, rel=1e-3)  # +4e-3 per dimension


def test_unnormalised_constant_advantage_moves_log_std_otherwise() -> None:
    """The control of the test above: the same constant advantage 1 left raw gives log_std a
    policy-loss gradient too, so the flag really reaches the update."""
    policy, cfg = small_policy(lr=ENTROPY_STEP_LR, entropy_coef=ENTROPY_STEP_COEF, value_loss_coef=0.0,
                               ppo_epochs=ENTROPY_STEP_EPOCHS, num_minibatches=1, use_gae=False,
                               normalize_advantages=False)
    storage = one_decision_rollout(policy, 1.0)
    start = policy.log_std.detach().clone()
    PPO(policy, cfg).update(storage)
    step = cfg.lr * ENTROPY_STEP_COEF / (ENTROPY_STEP_COEF + cfg.adam_eps)
    moved = (policy.log_std.detach() - start).tolist()
    assert moved != pytest.approx([ENTROPY_STEP_EPOCHS * step] * 2, rel=1e-2)


@pytest.mark.parametrize("value_loss_coef", [0.0, 0.5])
def test_only_the_value_loss_reaches_the_critic_head(value_loss_coef: float) -> None:
    """``policy.critic`` (the last linear layer to V) is fed only by the value loss; with
    value_loss_coef 0 (and no entropy bonus) its gradient is exactly 0, and Adam's step on a
    zero gradient is 0: bit-identical weights, while the shared trunk and actor still move."""
    policy, cfg = small_policy(lr=1e-3, value_loss_coef=value_loss_coef, entropy_coef=0.0, num_minibatches=2)
    storage = RolloutStorage(4, 2, (CHANNELS, SMALL, SMALL))
    fill_rollout(policy, storage, torch.Generator().manual_seed(2))
    critic = [p.detach().clone() for p in policy.critic.parameters()]
    trunk = policy.fc[0].weight.detach().clone()
    actor = policy.actor_mean.weight.detach().clone()
    PPO(policy, cfg).update(storage)
    unchanged = [torch.equal(p, q) for p, q in zip(policy.critic.parameters(), critic)]
    # coef 0: 0 * dJ_V = 0 everywhere on the head; coef 0.5: the head learns
    assert unchanged == ([True, True] if value_loss_coef == 0.0 else [False, False])
    assert not torch.equal(policy.fc[0].weight, trunk) and not torch.equal(policy.actor_mean.weight, actor)


def test_state_dict_round_trip_resumes_exactly() -> None:
    policy, cfg = small_policy(seed=0, num_minibatches=2, lr=1e-3)
    ppo = PPO(policy, cfg, seed=5)
    storage = RolloutStorage(4, 2, (CHANNELS, SMALL, SMALL))
    fill_rollout(policy, storage, torch.Generator().manual_seed(1))
    ppo.update(storage)
    buffer = io.BytesIO()
    torch.save(ppo.state_dict(), buffer)
    buffer.seek(0)

    other, _ = small_policy(seed=123, num_minibatches=2, lr=1e-3)
    resumed = PPO(other, cfg, seed=99)
    resumed.load_state_dict(torch.load(buffer))
    obs = torch.rand(3, CHANNELS, SMALL, SMALL)
    ids = torch.tensor([0, 40, 71]), torch.tensor([0, 3, 5])
    with torch.no_grad():
        a1 = policy.act(obs, *ids, generator=torch.Generator().manual_seed(7))
        a2 = other.act(obs, *ids, generator=torch.Generator().manual_seed(7))
    assert all(torch.equal(x, y) for x, y in zip(a1, a2))
    assert resumed.num_updates == 1

    # Weights without the optimiser state do not continue the same run.
    fresh_opt, _ = small_policy(seed=0, num_minibatches=2, lr=1e-3)
    fresh_opt.load_state_dict(policy.state_dict())
    no_moments = PPO(fresh_opt, cfg, seed=5)
    for learner in (ppo, resumed, no_moments):
        learner.update(storage)
    for p, q, r in zip(policy.parameters(), other.parameters(), fresh_opt.parameters()):
        assert torch.equal(p, q)
    assert any(not torch.equal(p, r) for p, r in zip(policy.parameters(), fresh_opt.parameters()))


def test_uint8_storage_is_exact_for_binary_maps_and_rejects_out_of_range() -> None:
    binary = (torch.rand(2, 3, 8, 8) > 0.5).float()
    stored = encode_obs(binary, "uint8")
    assert stored.dtype == torch.uint8 and torch.equal(decode_obs(stored), binary)
    graded = torch.tensor([0.0, 0.25, 0.5, 1.0])
    assert torch.allclose(decode_obs(encode_obs(graded, "uint8")), graded, atol=0.5 / 255)
    with pytest.raises(ValueError, match="\\[0, 1\\]"):
        encode_obs(torch.tensor([1.5]), "uint8")
    storage = RolloutStorage(20, 4, (14, 240, 240))
    assert storage.obs.element_size() == 1 and storage.obs.shape == (21, 4, 14, 240, 240)


def test_minibatches_cover_every_decision_once() -> None:
    storage = RolloutStorage(4, 2, (1, 2, 2), obs_dtype="float32")
    storage.returns[:-1] = torch.arange(8.0).reshape(4, 2)
    seen = [b["return"] for b in storage.minibatches(torch.zeros(4, 2), 3, torch.Generator().manual_seed(0))]
    assert [len(b) for b in seen] == [3, 3, 2]
    assert torch.equal(torch.sort(torch.cat(seen)).values, torch.arange(8.0))


def test_misuse_is_a_clear_error() -> None:
    policy, cfg = small_policy()
    storage = RolloutStorage(1, 1, (CHANNELS, SMALL, SMALL))
    with pytest.raises(RuntimeError, match="compute_returns"):
        PPO(policy, cfg).update(storage)
    with pytest.raises(RuntimeError, match="full"):
        storage.compute_returns(torch.zeros(1), 0.99, 0.95, True)
    z, zl = torch.zeros(1), torch.zeros(1, dtype=torch.long)
    obs = torch.zeros(1, CHANNELS, SMALL, SMALL)
    storage.insert(obs, zl, zl, torch.zeros(1, 2), z, z, z, z)
    with pytest.raises(RuntimeError, match="after_update"):
        storage.insert(obs, zl, zl, torch.zeros(1, 2), z, z, z, z)
    with pytest.raises(ValueError, match="obs must be"):
        storage.set_initial(torch.zeros(1, CHANNELS + 1, SMALL, SMALL), zl, zl)


def test_config_auto_minibatches_and_strict_fields() -> None:
    cfg = SemExpConfig()
    assert (cfg.minibatches_for(1), cfg.minibatches_for(5), cfg.minibatches_for(8)) == (1, 2, 4)
    assert SemExpConfig(num_minibatches=3).minibatches_for(8) == 3
    with pytest.raises(ConfigError, match="obs_dtype"):
        from_dict(SemExpConfig, {"obs_dtype": "int4"}, source="mine.yaml", prefix="semexp")
    with pytest.raises(ConfigError, match="semexp.clip"):
        from_dict(SemExpConfig, {"clip": 0.1}, source="mine.yaml", prefix="semexp")


def test_rollout_keeps_data_not_the_acting_graph() -> None:
    policy, _ = small_policy()
    storage = RolloutStorage(1, 2, (CHANNELS, SMALL, SMALL))
    obs, ids = torch.rand(2, CHANNELS, SMALL, SMALL), torch.zeros(2, dtype=torch.long)
    value, action, log_prob = policy.act(obs, ids, ids)  # with grad enabled on purpose
    assert value.requires_grad
    storage.insert(obs, ids, ids, action, log_prob, value, torch.zeros(2), torch.ones(2))
    assert not any(t.requires_grad for t in (storage.actions, storage.log_probs, storage.values))


def test_the_trainer_logs_an_update_field_by_field() -> None:
    """metrics.csv's PPO columns of one update (the policy loss under SemExp's name action_loss);
    clip fraction, gradient norm, explained variance and the count are not logged."""
    report = PpoUpdate(value_loss=1.0, policy_loss=2.0, entropy=3.0, approx_kl=4.0, clip_fraction=0.5,
                       grad_norm=6.0, explained_variance=0.25, num_updates=8)
    columns = metric_columns(report)
    assert columns == {"value_loss": 1.0, "action_loss": 2.0, "entropy": 3.0, "approx_kl": 4.0}
    assert set(columns) <= set(COLUMNS)
