"""The SemExp global policy: shapes and parameter counts at both profile sizes, the
Gaussian's log-prob and entropy against torch.distributions, sampling, the action-to-cell
convention, heading bins and the max-pool downscale."""

import math

import pytest
import torch

from objnav.agents.semexp import (
    SemExpPolicy,
    action_to_cell,
    cell_to_action,
    diag_gaussian_entropy,
    diag_gaussian_log_prob,
    orientation_bin,
)
from objnav.agents.semexp_config import SemExpConfig

CHANNELS = 14  # 4 local + 4 global SemExp channels + 6 goal categories
MAP = 240


def conv_params(c_in: int) -> int:
    """3x3 convs 32-64-128-64-32 with biases, counted by hand."""
    chans = [c_in, 32, 64, 128, 64, 32]
    return sum(a * b * 9 + b for a, b in zip(chans, chans[1:]))


def head_params(side: int) -> int:
    """Embeddings 72x8 and 6x8, FC (32 side^2 + 16) -> 256 -> 256, value 1, mean 2, log-std 2."""
    emb = 72 * 8 + 6 * 8
    fc = (32 * side * side + 16) * 256 + 256 + 256 * 256 + 256
    return emb + fc + (256 + 1) + (256 * 2 + 2) + 2


@pytest.mark.parametrize("input_size, side", [(240, 15), (120, 7), (96, 6)])
def test_output_shapes_and_parameter_count(input_size: int, side: int) -> None:
    policy = SemExpPolicy(CHANNELS, SemExpConfig(input_size=input_size))
    count = sum(p.numel() for p in policy.parameters())
    assert count == conv_params(CHANNELS) + head_params(side)
    if input_size == MAP:
        assert 2.0e6 < count < 2.2e6  # dominated by the 7216 x 256 first FC layer
    obs = (torch.rand(2, CHANNELS, MAP, MAP) > 0.9).float()
    orient, goal = torch.tensor([0, 71]), torch.tensor([0, 5])
    with torch.no_grad():
        value, action, log_prob = policy.act(obs, orient, goal)
        v2, lp2, ent = policy.evaluate_actions(obs, orient, goal, action)
    assert value.shape == (2,) and action.shape == (2, 2) and log_prob.shape == (2,)
    assert v2.shape == (2,) and lp2.shape == (2,) and ent.shape == (2,)
    assert torch.allclose(v2, value) and torch.allclose(lp2, log_prob, atol=1e-5)


def test_log_prob_and_entropy_match_torch_distributions() -> None:
    gen = torch.Generator().manual_seed(0)
    mean = torch.randn(5, 2, generator=gen)
    log_std = torch.tensor([-0.7, 0.4])
    action = torch.randn(5, 2, generator=gen) * 2
    reference = torch.distributions.Normal(mean, log_std.exp())
    assert torch.allclose(diag_gaussian_log_prob(action, mean, log_std), reference.log_prob(action).sum(-1), atol=1e-6)
    assert diag_gaussian_entropy(log_std).item() == pytest.approx(reference.entropy()[0].sum().item(), abs=1e-6)
    # One value by hand: N(0; 0, 1) per dimension is -log(2 pi)/2.
    zero = torch.zeros(1, 2)
    assert diag_gaussian_log_prob(zero, zero, torch.zeros(2)).item() == pytest.approx(-math.log(2 * math.pi))


def test_sampling_spread_follows_log_std_and_deterministic_is_mean() -> None:
    policy = SemExpPolicy(3, SemExpConfig(input_size=16, log_std_init=math.log(0.5)))
    obs = torch.zeros(1, 3, 16, 16).expand(4000, -1, -1, -1)
    ids = torch.zeros(4000, dtype=torch.long)
    with torch.no_grad():
        mean = policy(obs[:1], ids[:1], ids[:1])[1]
        _, samples, _ = policy.act(obs, ids, ids, generator=torch.Generator().manual_seed(3))
        _, det, _ = policy.act(obs[:1], ids[:1], ids[:1], deterministic=True)
    assert torch.allclose(det, mean)
    assert torch.allclose(samples.std(0), torch.tensor([0.5, 0.5]), atol=0.03)
    assert torch.allclose(samples.mean(0), mean[0], atol=0.03)
    with torch.no_grad():
        again = policy.act(obs, ids, ids, generator=torch.Generator().manual_seed(3))[1]
    assert torch.equal(samples, again)


def test_gradients_reach_every_parameter() -> None:
    policy = SemExpPolicy(3, SemExpConfig(input_size=16))
    obs = torch.rand(3, 3, 32, 32)
    ids = torch.tensor([1, 2, 3])
    value, log_prob, entropy = policy.evaluate_actions(obs, ids, ids, torch.randn(3, 2))
    (value.sum() + log_prob.sum() + entropy.sum()).backward()
    for name, param in policy.named_parameters():
        if name.startswith("goal_emb") or name.startswith("orientation_emb"):
            assert param.grad[ids].abs().sum() > 0, name
        else:
            assert param.grad is not None and param.grad.abs().sum() > 0, name


def test_action_to_cell_convention() -> None:
    size = 240
    actions = torch.tensor([[0.0, 0.0], [-20.0, 20.0], [20.0, -20.0], [math.log(3.0), 0.0]])
    cells = action_to_cell(actions, size)
    # sigmoid(0) = 0.5 -> cell 120; saturated ends clip to 0 and 239; sigmoid(ln 3) = 0.75 -> 180
    assert cells.tolist() == [[120, 120], [0, 239], [239, 0], [180, 120]]
    every = torch.stack(torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij"), -1).reshape(-1, 2)
    assert torch.equal(action_to_cell(cell_to_action(every, size), size), every)


def test_orientation_bins_are_five_degrees_centred_on_multiples_of_five() -> None:
    degrees = torch.tensor([0.0, 2.4, 2.6, 5.0, 30.0, 180.0, -5.0, -2.4, 357.4, 357.6, 725.0])
    bins = orientation_bin(torch.deg2rad(degrees))
    assert bins.tolist() == [0, 0, 1, 1, 6, 36, 71, 0, 71, 0, 1]
    # Twelve 30-degree turns accumulated in float32 stay on their bins.
    turns = torch.cumsum(torch.full((12,), math.radians(30.0), dtype=torch.float32), 0)
    assert orientation_bin(turns).tolist() == [6 * (k + 1) % 72 for k in range(12)]


def test_downscale_keeps_a_single_occupied_cell() -> None:
    obs = torch.zeros(1, CHANNELS, MAP, MAP)
    obs[0, 0, 200, 37] = 1.0
    half = SemExpPolicy(CHANNELS, SemExpConfig(input_size=120)).downscale(obs)
    assert half.shape == (1, CHANNELS, 120, 120)
    assert half[0, 0].nonzero().tolist() == [[100, 18]] and half.sum() == 1
    # 240 -> 96: windows [floor(2.5 i), ceil(2.5 (i + 1))) overlap, so cell 37 shows in bins 14 and 15.
    small = SemExpPolicy(CHANNELS, SemExpConfig(input_size=96)).downscale(obs)
    assert small[0, 0].nonzero().tolist() == [[80, 14], [80, 15]]


def test_bad_inputs_are_clear_errors() -> None:
    policy = SemExpPolicy(3, SemExpConfig(input_size=16))
    ids = torch.zeros(2, dtype=torch.long)
    with pytest.raises(ValueError, match="\\(B, 3, S, S\\)"):
        policy(torch.zeros(2, 4, 16, 16), ids, ids)
    with pytest.raises(ValueError, match="floating point"):
        policy(torch.zeros(2, 3, 16, 16, dtype=torch.uint8), ids, ids)
    with pytest.raises(ValueError, match="smaller than semexp.input_size"):
        policy(torch.zeros(2, 3, 8, 8), ids, ids)
    with pytest.raises(ValueError, match="orientation"):
        policy(torch.zeros(2, 3, 16, 16), torch.tensor([0, 72]), ids)
    with pytest.raises(ValueError, match="goal"):
        policy(torch.zeros(2, 3, 16, 16), ids, torch.tensor([6, 0]))
    with pytest.raises(ValueError, match="input_size"):
        SemExpPolicy(3, SemExpConfig(input_size=8))
