"""Learned goal policies (DrQ, SemExp) in the modular agent, and the registry's checkpoint factories."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.agents.episode import run_episode
from objnav.agents.base import PolicyContext
from objnav.agents.drq import action_to_cell
from objnav.agents.learned import (
    DrqGoalPolicy,
    LearnedAgentFactory,
    SemExpGoalPolicy,
    build_policy,
    decode_map,
    effective_mapping,
    encode_map,
)
from objnav.agents.registry import make_agent
from objnav.agents.semexp import diag_gaussian_log_prob, orientation_bin
from objnav.config import to_dict
from objnav.eval.harness import evaluate
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import load_split
from objnav.task.env import ObjectNavEnv
from objnav.train.api import make_learner, resolve_config
from objnav.checkpoints import CheckpointError
from objnav.train.episodes import StreamState
from objnav.train.loop import TrainingLoop
from train_helpers import MAX_STEPS, VAL_SPLIT, tiny_config

DATASET_SPLITS = [VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

LOCAL = 120  # tiny_config's local window


def context(channels: int, goal: int = 2, heading: float = 0.5, seed: int = 0) -> PolicyContext:
    g = torch.Generator().manual_seed(seed)
    maps = (torch.rand(1, channels, LOCAL, LOCAL, generator=g) > 0.8).float()
    return PolicyContext(policy_input=maps, local_maps=np.zeros((8, LOCAL, LOCAL), np.float32),
                         agent_local_rc=np.array([60, 60]), heading=heading, goal=goal, step=0)


def only_cell(mask: np.ndarray) -> tuple[int, int]:
    rows, cols = np.nonzero(mask)
    assert len(rows) == 1
    return int(rows[0]), int(cols[0])


def checkpoint_of(kind: str, out: Path, *extra: str) -> Path:
    """A real training checkpoint of an untrained learner (what ``objnav train`` writes)."""
    cfg = resolve_config(tiny_config(*extra), kind)
    channels = policy_channels(cfg.mapping)
    learner = make_learner(kind, cfg, channels)
    loop = TrainingLoop(cfg, learner, None, [StreamState.start(0, 3, 0)], out, channels, ["h"], None, False)
    return loop.checkpoint()


def test_maps_are_stored_exactly() -> None:
    x = torch.tensor([[[[0.0, 1.0], [20 / 255, 1 / 255]]]])
    assert torch.equal(decode_map(encode_map(x))[None], x)
    assert encode_map(x).dtype == np.uint8


def test_drq_policy_goes_to_the_cell_of_its_action() -> None:
    cfg = resolve_config(tiny_config(), "drq")
    channels = policy_channels(cfg.mapping)
    policy = build_policy("drq", cfg, channels)
    assert isinstance(policy, DrqGoalPolicy)
    ctx = context(channels)
    policy.begin_episode(seed=1, sample=False)
    greedy = policy.decide(ctx)
    expected = policy.agent.act(ctx.policy_input, torch.tensor([ctx.goal]), sample=False)
    row, col = action_to_cell(expected, LOCAL)
    assert only_cell(greedy.goal_mask) == (int(row[0]), int(col[0]))
    np.testing.assert_array_equal(greedy.action, expected[0].numpy())
    record = policy.records[0]
    assert record.obs.shape == (channels, cfg.drq.input_size, cfg.drq.input_size) and not record.random
    np.testing.assert_array_equal(record.obs, encode_map(policy.agent.preprocess(ctx.policy_input)))
    assert np.array_equal(policy.decide(ctx).action, greedy.action)  # the mode does not move
    draws = []
    for seed in (4, 4, 5):
        policy.begin_episode(seed=seed, sample=True)
        draws.append(policy.decide(ctx).action)
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    assert np.abs(np.stack(draws)).max() <= 1.0


def test_semexp_policy_goes_to_the_sigmoid_cell_of_its_mean() -> None:
    cfg = resolve_config(tiny_config(), "semexp")
    channels = policy_channels(cfg.mapping)
    policy = build_policy("semexp", cfg, channels)
    assert isinstance(policy, SemExpGoalPolicy)
    ctx = context(channels, goal=4, heading=-2.0)
    policy.begin_episode(seed=0, sample=False)
    decision = policy.decide(ctx)
    obs = policy.policy.downscale(ctx.policy_input)
    orient = orientation_bin(torch.tensor([-2.0]), cfg.semexp.orientation_bins)
    with torch.no_grad():
        value, mean = policy.policy(obs, orient, torch.tensor([4]))
    cell = torch.floor(torch.sigmoid(mean[0]) * LOCAL).long().clamp(0, LOCAL - 1)
    assert only_cell(decision.goal_mask) == (int(cell[0]), int(cell[1]))
    record = policy.records[0]
    assert record.orientation == int(orient[0]) and record.value == pytest.approx(float(value[0]))
    policy.begin_episode(seed=3, sample=True)
    policy.decide(ctx)
    sampled = policy.records[0]
    log_prob = diag_gaussian_log_prob(torch.from_numpy(sampled.action), mean[0], policy.policy.log_std.detach())
    assert sampled.log_prob == pytest.approx(float(log_prob), abs=1e-5)


def test_goal_map_channel_puts_the_target_first() -> None:
    cfg = tiny_config("drq.goal_map_channel=true", "semexp.goal_map_channel=false")
    assert effective_mapping(cfg, "drq").goal_channel == "first"
    assert effective_mapping(cfg, "semexp").goal_channel == "none"
    cfg = tiny_config("drq.goal_map_channel=false", "semexp.goal_map_channel=true")
    assert effective_mapping(cfg, "drq").goal_channel == "none"
    assert effective_mapping(cfg, "semexp").goal_channel == "first"
    assert effective_mapping(tiny_config("mapping.goal_channel=extra", "drq.goal_map_channel=true"),
                             "drq").goal_channel == "extra"


def test_factory_travels_to_workers_and_rebuilds_the_same_policy(tmp_path: Path) -> None:
    cfg = resolve_config(tiny_config(), "drq")
    channels = policy_channels(cfg.mapping)
    learner = make_learner("drq", cfg, channels)
    factory = LearnedAgentFactory("drq", to_dict(cfg), channels, learner.policy_state())
    ctx = context(channels)
    before = factory.policy()
    before.begin_episode(0, sample=False)
    copy = pickle.loads(pickle.dumps(factory))
    assert copy._policy is None
    after = copy.policy()
    after.begin_episode(0, sample=False)
    assert np.array_equal(before.decide(ctx).action, after.decide(ctx).action)
    wider = dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, local_cells=200, global_cells=400))
    with pytest.raises(ValueError, match="local_cells=120"):
        factory(wider, 0)
    fewer = dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, num_categories=5))
    with pytest.raises(ValueError, match="num_categories"):
        factory(fewer, 0)


def test_evaluation_acts_greedily_for_drq_and_samples_for_semexp_like_semexp() -> None:
    for kind, samples in (("drq", False), ("semexp", True)):
        cfg = resolve_config(tiny_config(), kind)
        channels = policy_channels(cfg.mapping)
        factory = LearnedAgentFactory(kind, to_dict(cfg), channels, make_learner(kind, cfg, channels).policy_state())
        ctx = context(channels)
        actions = []
        for seed in (0, 0, 1):
            factory(cfg, seed)  # what the harness does for an episode of that seed
            actions.append(factory.policy().decide(ctx).action)
        assert factory.policy().sample is samples
        assert np.array_equal(actions[0], actions[1])  # the same episode seed acts the same
        assert np.array_equal(actions[0], actions[2]) is not samples  # another seed: another draw


def test_registry_agents_from_checkpoints_run_episodes(root: Path, tmp_path: Path) -> None:
    cfg = tiny_config()
    drq = checkpoint_of("drq", tmp_path / "drq")
    summary = evaluate("drq", cfg, VAL_SPLIT, 1, 1, tmp_path / "eval", root=root, checkpoint=drq, progress=False)
    assert summary.episodes == 1 and summary.checkpoint == str(drq.resolve())
    assert 1 <= summary.steps.mean <= MAX_STEPS
    semexp = checkpoint_of("semexp", tmp_path / "semexp")
    agent = make_agent("semexp", cfg, 0, checkpoint=semexp)
    assert agent.name == "modular-semexp"
    env = ObjectNavEnv(load_split(root, VAL_SPLIT), root / "scenes", sim_cfg=cfg.sim, task_cfg=cfg.task)
    info = run_episode(env, agent, cfg.mapping, options={"episode_index": 0}, seed=0)
    assert 1 <= info["steps"] <= MAX_STEPS and agent.decisions >= 1
    # The policy's input layout comes from the checkpoint, not the evaluation config.
    first = checkpoint_of("drq", tmp_path / "first", "drq.goal_map_channel=true")
    assert make_agent("drq", cfg, 0, checkpoint=first).mapping_cfg.goal_channel == "first"


def test_bad_checkpoints_are_clear_errors_naming_the_file(tmp_path: Path) -> None:
    cfg = tiny_config()
    missing = tmp_path / "runs" / "nope" / "last.pt"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        make_agent("drq", cfg, 0, checkpoint=missing)
    with pytest.raises(ValueError, match=r"^agent 'drq' needs a checkpoint \(`--checkpoint PATH` on the command line"):
        make_agent("drq", cfg, 0)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt.pt"):
        make_agent("drq", cfg, 0, checkpoint=corrupt)
    semexp = checkpoint_of("semexp", tmp_path / "semexp")
    with pytest.raises(CheckpointError, match="a 'semexp' checkpoint, not 'drq'"):
        make_agent("drq", cfg, 0, checkpoint=semexp)
    drq = checkpoint_of("drq", tmp_path / "drq")
    with pytest.raises(ValueError, match=f"{drq.resolve()}.*local_cells"):
        make_agent("drq", tiny_config("mapping.global_cells=480", "mapping.local_cells=240"), 0, checkpoint=drq)


def test_the_committed_policy_file_of_an_older_version_loads() -> None:
    """``models/drq_cpu_v1.pt`` was exported before the embodiment section: read in today's layout."""
    from objnav.checkpoints import read_policy
    from objnav.train.config import load_config

    path = Path(__file__).resolve().parents[1] / "models" / "drq_cpu_v1.pt"
    raw = torch.load(path, map_location="cpu", weights_only=True)
    assert "agent_radius_m" in raw["config"]["sim"]  # the old layout
    policy = read_policy(path)
    assert policy.kind == "drq" and policy.in_channels == raw["in_channels"]
    assert policy.config["embodiment"]["agent_radius_m"] == raw["config"]["sim"]["agent_radius_m"]
    assert "agent_radius_m" not in policy.config["sim"] and "decision_interval_steps" not in policy.config["drq"]
    # It was trained with SemExp's 480-cell map (the default grew to 560 cells for dataset v2).
    agent = make_agent("drq", load_config("cpu", overrides=["mapping.global_cells=480"]), 0, checkpoint=path)
    assert agent.mapping_cfg.goal_channel == raw["config"]["mapping"]["goal_channel"]
    for net in ("encoder", "actor"):
        loaded = getattr(agent.policy.agent, net).state_dict()
        assert all(torch.equal(loaded[k], v) for k, v in raw["policy_state"][net].items())


def test_the_committed_policy_is_table_one_drq_run_and_acts_on_the_default_profile() -> None:
    """``models/drq_cpu.pt`` (what ``make demo`` shows) is the DrQ row of Table I: same config, same frames."""
    import csv

    import yaml

    from objnav.checkpoints import read_policy
    from objnav.config import upgrade_stored
    from objnav.train.config import Config, load_config

    repo = Path(__file__).resolve().parents[1]
    run = repo / "results" / "paper" / "training" / "drq"
    raw = torch.load(repo / "models" / "drq_cpu.pt", map_location="cpu", weights_only=True)
    with (run / "metrics.csv").open() as f:
        last_frames = int(list(csv.DictReader(f))[-1]["frames"])
    assert raw["source"]["frames"] == last_frames
    policy = read_policy(repo / "models" / "drq_cpu.pt")
    trained = upgrade_stored(yaml.safe_load((run / "config.yaml").read_text()), Config, "config.yaml")
    # Both in today's layout (a setting added since, such as train.processes, takes its default).
    assert upgrade_stored(policy.config, Config, "drq_cpu.pt") == trained
    assert policy.config["perception"]["kind"] == "learned"
    agent = make_agent("drq", load_config("cpu"), 0, checkpoint=repo / "models" / "drq_cpu.pt")
    assert agent.mapping_cfg.goal_channel == trained["mapping"]["goal_channel"]
