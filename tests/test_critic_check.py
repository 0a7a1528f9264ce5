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


def test_whole_check_of_a_real_checkpoint(root: Path, tmp_path: Path) -> None:
    run = checkpoint_of("drq", tmp_path / "run").parent
    check = run_critic_check(run, root=root, split=VAL_SPLIT, episodes_per_scene=2, out=tmp_path / "out",
                             progress=False, notice=lambda s: None)
    stored = json.loads((tmp_path / "out" / DECISIONS_FILE).read_text())
    assert check.all.decisions == len(stored["decisions"]) >= 2 and check.all.episodes == 2
    assert all(math.isfinite(r["q"]) and math.isfinite(r["return"]) for r in stored["decisions"])
    assert (tmp_path / "out" / PLOT_FILE).stat().st_size > 0
    assert "Pearson r" in (tmp_path / "out" / REPORT_FILE).read_text()


def test_a_missing_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CriticCheckError, match="no checkpoint"):
        run_critic_check(tmp_path, root=tmp_path, progress=False)
