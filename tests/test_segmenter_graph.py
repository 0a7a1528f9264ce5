"""The learned segmenter as a traced TorchScript graph: the eager module's scores, and the
same decisions of an agent, or no graph at all where the two differ."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.perception.learned import LearnedSegmenter, save_weights
from objnav.perception.records import TrainingRecord
from objnav.perception.network import MobileNetV3LRASPP, SegmenterArch
from objnav.sim.categories import NUM_GOALS
from segmenter_helpers import H, W, random_frame

pytestmark = pytest.mark.usefixtures("one_thread")


def _settled_net(seed: int, in_depth: bool) -> MobileNetV3LRASPP:
    """A small network with BatchNorm statistics moved off their initial values."""
    torch.manual_seed(seed)
    net = MobileNetV3LRASPP(SegmenterArch(in_depth=in_depth, width=0.5))
    net.train()
    with torch.no_grad():
        net(torch.rand(4, net.arch.in_channels, H, W))
    return net.eval()


@pytest.mark.parametrize("in_depth", [True, False])
def test_traced_graph_gives_the_eager_scores(in_depth: bool) -> None:
    net = _settled_net(2, in_depth)
    reference = MobileNetV3LRASPP(net.arch)
    reference.load_state_dict(net.state_dict())
    graph, eager = LearnedSegmenter(net, 5.0), LearnedSegmenter(reference, 5.0, graph=False)
    rng = np.random.default_rng(3)
    frames = [random_frame(rng) for _ in range(3)]
    first = frames[0]
    assert graph.graphs.uses_graph(torch.as_tensor(first.rgb)[None], torch.as_tensor(first.depth)[None])
    assert not eager.graphs.uses_graph(torch.as_tensor(first.rgb)[None], torch.as_tensor(first.depth)[None])
    for obs in frames:  # frames after the one traced on, and a batch of another shape
        assert torch.allclose(graph.predict(obs), eager.predict(obs), rtol=0.0, atol=1e-5)
    assert torch.allclose(graph.predict_batch(frames), eager.predict_batch(frames), rtol=0.0, atol=1e-5)
    # and both are what the trained network computes: the softmax of the unfolded network
    parts = [torch.as_tensor(first.rgb)[None].permute(0, 3, 1, 2).float() / 255.0]
    if in_depth:
        parts.append(torch.as_tensor(first.depth)[None, None] / 5.0)
    with torch.inference_mode():
        expected = torch.softmax(_settled_net(2, in_depth)(torch.cat(parts, dim=1)), 1)[0, 1:]
    assert torch.allclose(graph.predict(first), expected, rtol=0.0, atol=1e-5)


class _CallCounting(MobileNetV3LRASPP):
    """A network whose goal logits grow with every call: a trace freezes the count, so the
    traced graph disagrees with the eager module and must not be used."""

    calls = 0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        logits = super().forward(x)
        return torch.cat([logits[:, :1], logits[:, 1:] + float(self.calls)], dim=1)


def test_a_graph_that_differs_from_eager_is_not_used() -> None:
    torch.manual_seed(4)
    net = _CallCounting(SegmenterArch(width=0.5)).eval()
    seg = LearnedSegmenter(net, 5.0)
    obs = random_frame(np.random.default_rng(5))
    with pytest.warns(UserWarning, match="running eagerly"):
        used = seg.graphs.uses_graph(torch.as_tensor(obs.rgb)[None], torch.as_tensor(obs.depth)[None])
    assert not used
    with torch.inference_mode():  # the eager module's answer for this (next) call
        calls = net.calls
        got = seg.predict(obs)
    assert net.calls == calls + 1 and tuple(got.shape) == (NUM_GOALS, H, W)


def test_an_agent_decides_the_same_with_the_graph_as_eagerly(tmp_path: Path) -> None:
    from objnav.agents.base import EpisodeInfo
    from objnav.agents.registry import make_agent
    from objnav.mapping.channels import FIRST_CATEGORY
    from objnav.train.config import load_config

    net = _settled_net(6, True)
    with torch.no_grad():  # goal 0 ("chair") wins on part of each frame: detections reach the tracker
        net.high_classifier.bias[1] += 3.0
    weights = tmp_path / "seg.pt"
    save_weights(weights, net, 5.0, TrainingRecord())
    cfg = load_config("cpu", overrides=["perception.kind=learned", f"perception.weights={weights}"])
    agents = [make_agent("frontier", cfg, 0) for _ in range(2)]
    agents[1].segmenter.graphs.enabled = False
    rng = np.random.default_rng(8)
    frames = [random_frame(rng) for _ in range(8)]
    for step, obs in enumerate(frames):
        obs.pose[:] = (0.2 * step, 0.05 * step, 0.1 * step)
    runs = []
    for agent in agents:
        agent.reset(EpisodeInfo())
        actions = [agent.act(obs) for obs in frames]
        runs.append((actions, agent.state.maps[0].clone(), agent.tracker.log_odds.copy(), agent.tracker.views.copy()))
    (a_graph, m_graph, lo_graph, v_graph), (a_eager, m_eager, lo_eager, v_eager) = runs
    assert a_graph == a_eager
    assert torch.equal(m_graph[:FIRST_CATEGORY], m_eager[:FIRST_CATEGORY])
    assert torch.allclose(m_graph, m_eager, rtol=0.0, atol=1e-5) and float(m_graph[FIRST_CATEGORY].max()) > 0.5
    assert np.array_equal(lo_graph, lo_eager) and np.array_equal(v_graph, v_eager) and v_graph.max() > 0
