"""The critic check: soft returns, log-probabilities and the fit, against hand-computed numbers,
and a whole check of a real (untrained) DrQ checkpoint on the tiny val house."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.agents.drq import squashed_log_prob, squashed_sample
from objnav.train.critic_check import (
    DECISIONS_FILE, PLOT_FILE, REPORT_FILE, CriticCheckError, fit, run_critic_check, soft_returns,
)
from test_learned import checkpoint_of
from train_helpers import VAL_SPLIT

DATASET_SPLITS = [VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")


def test_soft_returns_by_hand() -> None:
    # G2 = 3; G1 = 2 + 0.9 (3 - 0.5 * -3) = 6.05; G0 = 1 + 0.9 (6.05 - 0.5 * -2) = 7.345
    g = soft_returns(np.array([1.0, 2.0, 3.0]), np.array([-1.0, -2.0, -3.0]), alpha=0.5, gamma=0.9, bootstrap=0.0)
    assert np.allclose(g, [7.345, 6.05, 3.0])
    # a cut episode: V(s_T) = 10 is discounted once into the last decision's return
    assert soft_returns(np.array([1.0]), np.array([0.0]), 0.5, 0.9, 10.0)[0] == pytest.approx(10.0)


def test_squashed_log_prob_inverts_the_squashed_sample() -> None:
    g = torch.Generator().manual_seed(0)
    mu, log_std = torch.randn(64, 2, generator=g), torch.randn(64, 2, generator=g).clamp(-2, 1)
    noise = torch.randn(64, 2, generator=g)
    action, log_prob = squashed_sample(mu, log_std, noise)
    keep = action.abs().amax(1) < 0.999  # atanh is ill-conditioned at the boundary
    assert torch.allclose(squashed_log_prob(mu, log_std, action)[keep], log_prob[keep], atol=1e-3)


def test_fit_of_a_calibrated_and_an_overestimating_critic() -> None:
    g = np.linspace(-1.0, 3.0, 50)
    same = fit(g, g, episodes=5)
    assert same.pearson_r == pytest.approx(1.0) and same.slope == pytest.approx(1.0) and same.mean_error == 0.0
    over = fit(2.0 * g + 1.0, g, episodes=5)
    assert over.pearson_r == pytest.approx(1.0) and over.slope == pytest.approx(0.5)
    assert over.mean_error == pytest.approx(float((g + 1.0).mean()))
    assert len(over.decile_q) == 10 and over.decile_q == sorted(over.decile_q)


def test_whole_check_of_a_real_checkpoint(root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The fit's numbers follow from the stored decisions, and a stored Q is the checkpoint's
    own min(Q1, Q2) of what was done (not the max, a target critic or a shifted crop)."""
    import objnav.train.critic_check as critic_check

    run = checkpoint_of("drq", tmp_path / "run").parent
    seen: list[tuple[np.ndarray, np.ndarray, int]] = []  # each episode's (obs, actions, goal), in order
    real_evaluate = critic_check.evaluate_decisions

    def recording(agent, obs, actions, goal):
        seen.append((np.array(obs), np.array(actions), int(goal)))
        return real_evaluate(agent, obs, actions, goal)

    monkeypatch.setattr(critic_check, "evaluate_decisions", recording)
    check = run_critic_check(run, root=root, split=VAL_SPLIT, episodes_per_scene=2, out=tmp_path / "out",
                             progress=False, notice=lambda s: None)
    stored = json.loads((tmp_path / "out" / DECISIONS_FILE).read_text())
    assert check.all.decisions == len(stored["decisions"]) >= 2 and check.all.episodes == 2
    assert all(math.isfinite(r["q"]) and math.isfinite(r["return"]) for r in stored["decisions"])
    assert (tmp_path / "out" / PLOT_FILE).stat().st_size > 0
    assert "Pearson r" in (tmp_path / "out" / REPORT_FILE).read_text()
    q = np.array([r["q"] for r in stored["decisions"]])
    g = np.array([r["return"] for r in stored["decisions"]])
    assert q.std() > 0 and g.std() > 0  # a defined correlation: the check below is not nan == nan
    # Pearson r of the stored (Q, G) pairs by numpy, not by the check's fit.
    assert check.all.pearson_r == pytest.approx(float(np.corrcoef(q, g)[0, 1]), rel=1e-9)
    # Mean error Q - G over the stored decisions; the means of Q and G likewise.
    assert check.all.mean_error == pytest.approx(float(np.mean(q - g)), rel=1e-9, abs=1e-12)
    assert check.all.mean_q == pytest.approx(float(q.mean()), rel=1e-9, abs=1e-12)
    assert check.all.mean_return == pytest.approx(float(g.mean()), rel=1e-9, abs=1e-12)
    assert stored["check"]["all"]["pearson_r"] == pytest.approx(check.all.pearson_r, rel=1e-12)  # the file agrees

    from objnav.agents.drq import DrqAgent
    from objnav.checkpoints import read_checkpoint
    from objnav.config import from_dict
    from objnav.sim.categories import NUM_GOALS
    from objnav.train.checkpoint import LAST_CHECKPOINT
    from objnav.train.config import Config

    ckpt = read_checkpoint(run / LAST_CHECKPOINT)
    cfg = from_dict(Config, ckpt.config)
    agent = DrqAgent(cfg.drq, ckpt.in_channels, seed=cfg.seed + 1)  # another init: only the loaded weights count
    agent.load_state_dict(ckpt.learner)
    obs, actions, goal = seen[0]  # the first episode holds the first stored decision
    assert obs.dtype == np.uint8 and obs.shape[-1] == cfg.drq.input_size  # stored at the learner's input size
    lo = (cfg.drq.input_size - cfg.drq.crop_size) // 2  # the centre crop, by hand
    x = torch.from_numpy(obs[:1, :, lo:lo + cfg.drq.crop_size, lo:lo + cfg.drq.crop_size].astype(np.float32) / 255.0)
    onehot = torch.zeros(1, NUM_GOALS)
    onehot[0, goal] = 1.0
    with torch.no_grad():
        q1, q2 = agent.critic(agent.encoder(x), onehot, torch.as_tensor(actions[:1], dtype=torch.float32))
    assert q1.item() != pytest.approx(q2.item(), abs=1e-4)  # untrained heads differ: min and max are told apart
    # The first stored Q is min(Q1, Q2) of the online critic on that observation and action.
    assert stored["decisions"][0]["q"] == pytest.approx(min(q1.item(), q2.item()), rel=1e-5, abs=1e-6)


def test_a_missing_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CriticCheckError, match="no checkpoint"):
        run_critic_check(tmp_path, root=tmp_path, progress=False)


def test_the_command_lines_default_is_the_checks() -> None:
    """The CLI states its default as a literal (importing the check would load torch at the
    command line's start), so this keeps the two in step."""
    import inspect

    from objnav.cli.train import critic_check_command
    from objnav.train.critic_check import CRITIC_CHECK_EPISODES_PER_SCENE, run_critic_check

    option = inspect.signature(critic_check_command).parameters["episodes_per_scene"].default
    assert option.default == CRITIC_CHECK_EPISODES_PER_SCENE
    assert inspect.signature(run_critic_check).parameters["episodes_per_scene"].default == CRITIC_CHECK_EPISODES_PER_SCENE
