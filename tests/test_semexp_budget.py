"""SemExp-PPO on the cpu budget: the profile's learning rate follows the README's rule, and
with it the policy's log-std can move within the budget (with SemExp's own rate it cannot).

The bandit: each decision is its own episode, the reward is higher the closer the goal
lands to where the policy's mean points, so every PPO step pushes the log-std down. Adam
moves a parameter by at most about ``lr`` per step, so the reach of a schedule is
``lr x optimiser steps``: SemExp's 40k steps at 2.5e-5 reach 1.0, our 240k-frame run's 948
at 2.5e-5 only 0.024.
"""

from __future__ import annotations

import pytest
import torch

from objnav.agents.ppo import PPO, RolloutStorage
from objnav.agents.semexp import SemExpPolicy, action_to_unit
from objnav.agents.semexp_config import LEARNING_RATE, SEMEXP_TRAIN_FRAMES
from objnav.train.config import PAPER_FRAMES, load_config

pytestmark = pytest.mark.usefixtures("one_thread")

CHANNELS = 3
SMALL = 16  # the smallest map SemExp's four pools accept (the network's size does not set the reach)
DECISIONS = 40  # one round: two streams x SemExp's 20-decision rollout
CPU_UPDATES = 237  # PPO updates of the 240k-frame cpu run (README, Table I)
SHORT_UPDATES = 20
SEMEXP_FRAMES_PER_STEP = 250  # SemExp: 500 frames per env and update, 2 steps per env (N envs, N/2 minibatches)
ADAM_SLACK = 1.1  # Adam's step can exceed lr a little while its moment estimates warm up


def rule_lr() -> float:
    """README's rule: SemExp's lr x steps fitted into the paper's 1M frames."""
    return LEARNING_RATE * SEMEXP_TRAIN_FRAMES / PAPER_FRAMES


def bandit_log_std_change(lr: float, updates: int) -> tuple[float, int]:
    """Mean change of the log-std after ``updates`` PPO updates, and the optimiser steps made."""
    cpu = load_config("cpu").semexp
    cfg = cpu.__class__(**{**cpu.__dict__, "input_size": SMALL, "hidden_size": 32, "feature_size": 32, "lr": lr})
    torch.manual_seed(0)
    policy = SemExpPolicy(CHANNELS, cfg)
    ppo = PPO(policy, cfg, seed=0)
    gen = torch.Generator().manual_seed(1)
    start = policy.log_std.detach().clone()
    # A round's 40 decisions, each its own one-decision episode, as 40 envs of one step.
    zeros = torch.zeros(DECISIONS, dtype=torch.long)
    for _ in range(updates):
        storage = RolloutStorage(1, DECISIONS, (CHANNELS, SMALL, SMALL), obs_dtype="float32")
        obs = (torch.rand(DECISIONS, CHANNELS, SMALL, SMALL, generator=gen) > 0.7).float()
        storage.set_initial(obs, zeros, zeros)
        with torch.no_grad():
            value, action, log_prob = policy.act(obs, zeros, zeros, generator=gen)
            _, mean = policy(obs, zeros, zeros)
            reward = -(action_to_unit(action) - action_to_unit(mean)).norm(dim=-1)
            storage.insert(obs, zeros, zeros, action, log_prob, value, reward, torch.zeros(DECISIONS))
        storage.compute_returns(torch.zeros(DECISIONS), cfg.gamma, cfg.gae_lambda, cfg.use_gae)
        ppo.update(storage)
    steps = updates * cfg.ppo_epochs * cfg.minibatches_for(load_config("cpu").train.workers)
    return float((policy.log_std.detach() - start).mean()), steps


def test_cpu_profile_learning_rate_follows_the_rule() -> None:
    """lr x steps of SemExp's 10M-frame schedule fitted into the paper's 1M frames (README)."""
    assert load_config("cpu").semexp.lr == pytest.approx(rule_lr()) == pytest.approx(2.5e-4)
    assert load_config("paper").semexp.lr == LEARNING_RATE  # SemExp's own, for its own budget


@pytest.mark.parametrize("lr", [LEARNING_RATE, rule_lr()])
def test_log_std_moves_about_lr_per_optimiser_step(lr: float) -> None:
    """Adam's reach, lr per step, measured on the first updates (the signal is consistent then)."""
    change, steps = bandit_log_std_change(lr, SHORT_UPDATES)
    assert steps == 4 * SHORT_UPDATES  # the cpu profile's 4 epochs x 1 minibatch per update
    assert -ADAM_SLACK * lr * steps <= change <= -0.5 * lr * steps


def test_cpu_budget_reach_lets_the_log_std_move() -> None:
    """Reach over the 240k-frame run's 948 optimiser steps: 0.024 at SemExp's rate (std within
    2.4% of 1.0), 0.24 at the rule's (std down to 0.79), SemExp's own 40k steps: 1.0."""
    steps = 4 * CPU_UPDATES
    assert LEARNING_RATE * steps < 0.025 < 0.2 < load_config("cpu").semexp.lr * steps
    semexp_steps = SEMEXP_TRAIN_FRAMES // SEMEXP_FRAMES_PER_STEP
    assert LEARNING_RATE * semexp_steps == pytest.approx(1.0)
    # The rule gives the cpu run the share of SemExp's reach that DrQ's budget is of the paper's.
    share = load_config("cpu").train.total_frames / PAPER_FRAMES
    assert load_config("cpu").semexp.lr * steps == pytest.approx(share * LEARNING_RATE * semexp_steps, rel=0.02)


if __name__ == "__main__":  # the whole budget (about 25 s of CPU per rate): README's figures
    for rate in (LEARNING_RATE, rule_lr()):
        print(f"lr {rate:g}: log-std change {bandit_log_std_change(rate, CPU_UPDATES)[0]:+.4f} "
              f"over {4 * CPU_UPDATES} optimiser steps")
