"""Training pipeline on a tiny split: runs, logs, checkpoints, exact resume, rewards, PPO, export.

Pools, the actor lag and streams sharing processes: test_train_schedule.py.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from objnav.agents.learned import build_policy
from objnav.agents.modular import ModularAgent
from objnav.config import from_dict, to_dict
from objnav.mapping.channels import EXPLORED
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import load_split
from objnav.task.env import ObjectNavEnv
from objnav.train.api import TrainError, device_notice, resolve_config, train
from objnav.checkpoints import CheckpointError, export_policy, read_checkpoint
from objnav.train.checkpoint import LAST_CHECKPOINT, load_replay
from objnav.train.drq_trainer import DrqLearner
from objnav.train.metrics_log import COLUMNS, read_metrics
from objnav.train.rollout import run_training_episode
from train_helpers import (
    HALF, MAX_STEPS, SEED_DECISIONS, TRAIN_SPLIT, VAL_SPLIT, VOLATILE, RewardLog, assert_same, drq_config, tiny_config,
    train_kwargs,
)

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

FRAMES = 160  # two rounds of two 40-step episodes (more when an episode STOPs early)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def drq_run(root: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("drq_run")
    cfg = drq_config(FRAMES, f"train.eval_every_frames={HALF}", f"train.checkpoint_every_frames={HALF}")
    train("drq", cfg, out, **train_kwargs(root))
    return out


def test_training_run_writes_metrics_checkpoint_and_curve(drq_run: Path) -> None:
    rows = read_metrics(drq_run / "metrics.csv")
    frames = [r["frames"] for r in rows]
    assert frames == sorted(set(frames)) and frames[-1] >= FRAMES and frames[-2] < FRAMES
    for key in ("decisions", "episodes", "updates", "rounds"):
        values = [r[key] for r in rows]
        assert values == sorted(values), key
    assert [r["rounds"] for r in rows] == list(range(1, len(rows) + 1))
    assert all(r["episodes"] == 2 * r["rounds"] for r in rows)  # one episode per stream and round
    # Updates: one per decision from the max(seed_decisions, batch_size)-th on.
    learn_start = max(SEED_DECISIONS, 4)
    assert all(r["updates"] == max(0, r["decisions"] - learn_start) for r in rows)
    assert all(0.0 <= r["train_success"] <= 1.0 for r in rows)
    evaluated = [r for r in rows if r["eval_success"] is not None]
    assert evaluated[-1] is rows[-1] and all(r["eval_episodes"] == 1 for r in evaluated)
    expected, next_eval = [], HALF  # every HALF frames (at the round that reaches it) and at the end
    for r in rows:
        if r["frames"] >= next_eval or r is rows[-1]:
            expected.append(r["frames"])
            next_eval = max(next_eval, (r["frames"] // HALF + 1) * HALF)
    assert [r["frames"] for r in evaluated] == expected
    ckpt = read_checkpoint(drq_run / LAST_CHECKPOINT)
    assert ckpt.kind == "drq" and ckpt.frames == frames[-1]
    assert ckpt.counters["decisions"] == rows[-1]["decisions"]
    assert ckpt.config["train"]["total_frames"] == FRAMES
    replays = sorted(drq_run.glob("replay_*.pt"))
    assert [p.name for p in replays] == [ckpt.replay_file] and f"{frames[-1]:012d}" in replays[0].name
    assert (drq_run / "learning_curve.png").read_bytes()[:8] == PNG_MAGIC
    assert list(csv.reader((drq_run / "metrics.csv").open()))[0] == list(COLUMNS)
    assert len(list((drq_run / "eval").glob("frames_*/summary.json"))) == len(evaluated)


def test_resume_repeats_the_uninterrupted_run_bit_for_bit(root: Path, drq_run: Path, tmp_path: Path) -> None:
    """drq_run went straight to FRAMES (with evaluations); here: HALF, a crash, resume to FRAMES."""
    kw = train_kwargs(root)
    train("drq", drq_config(HALF, "train.eval_every_frames=0"), tmp_path, plot=False, **kw)
    first = read_metrics(tmp_path / "metrics.csv")
    # A row written after the checkpoint by a run that then crashed: resume must drop it.
    with (tmp_path / "metrics.csv").open("a") as fh:
        fh.write(",".join([str(first[-1]["frames"] + 7)] + [""] * (len(COLUMNS) - 1)) + "\n")
    with pytest.raises(TrainError, match="pass --resume"):
        train("drq", drq_config(FRAMES, "train.eval_every_frames=0"), tmp_path, **kw)
    with pytest.raises(TrainError, match="drq.hidden_dim"):
        train("drq", drq_config(FRAMES, "train.eval_every_frames=0", "drq.hidden_dim=16"), tmp_path, resume=True, **kw)
    train("drq", drq_config(FRAMES, "train.eval_every_frames=0"), tmp_path, resume=True, **kw)
    rows = read_metrics(tmp_path / "metrics.csv")
    full = read_metrics(drq_run / "metrics.csv")
    assert [r["frames"] for r in rows] == [r["frames"] for r in full]  # no duplicated or lost rows
    for key in ("decisions", "episodes", "updates", "train_success", "train_return", "critic_loss", "alpha"):
        assert [r[key] for r in rows] == [r[key] for r in full], key
    a, b = read_checkpoint(drq_run / LAST_CHECKPOINT), read_checkpoint(tmp_path / LAST_CHECKPOINT)
    for key in ("learner", "learner_extra", "streams", "recent", "rng"):
        assert_same(getattr(a, key), getattr(b, key), key)
    schedule = VOLATILE + ("next_eval", "next_checkpoint")  # the two runs evaluate and save at other times
    assert {k: v for k, v in a.counters.items() if k not in schedule} == \
        {k: v for k, v in b.counters.items() if k not in schedule}
    # The next action and the next replay batch are the same too.
    cfg = from_dict(type(drq_config(1)), a.config)
    agents, batches = [], []
    for run, ckpt in ((drq_run, a), (tmp_path, b)):
        learner = DrqLearner(cfg, ckpt.in_channels)
        learner.load_state_dict(ckpt.learner, ckpt.learner_extra)
        load_replay(learner.replay, run / ckpt.replay_file, ckpt.frames)
        agents.append(learner.agent)
        batches.append(learner.replay.sample(4))
    maps = (torch.rand(1, ckpt.in_channels, 120, 120, generator=torch.Generator().manual_seed(3)) > 0.8).float()
    goal = torch.tensor([2])
    assert torch.equal(agents[0].act(maps, goal, sample=True), agents[1].act(maps, goal, sample=True))
    assert torch.equal(batches[0].obs, batches[1].obs) and torch.equal(batches[0].reward, batches[1].reward)


class ExploredLog(ModularAgent):
    """The modular agent, noting after every step its explored area and decision count."""

    def act(self, obs):
        action = super().act(obs)
        cells = int((self.state.maps[0, EXPLORED] >= 0.5).sum())
        self.log.append((cells * self.mapping_cfg.cell_m ** 2, self.decisions))
        return action


def one_episode(root: Path, cfg, random_decisions: int = 0, sample: bool = True, seed: int = 11):
    cfg = resolve_config(cfg, "drq")
    policy = build_policy("drq", cfg, policy_channels(cfg.mapping))
    eps = load_split(root, TRAIN_SPLIT)
    env = RewardLog(ObjectNavEnv(eps, root / "scenes", sim_cfg=cfg.sim, task_cfg=cfg.task))
    agent = ExploredLog(policy, mapping_cfg=cfg.mapping, planner_cfg=cfg.planner, agent_cfg=cfg.agent)
    agent.log = []
    episode = run_training_episode(env, 1, seed, agent, policy, cfg.train, sample, random_decisions)
    return episode, env.rewards, agent.log


def test_transition_rewards_equal_a_hand_computation(root: Path) -> None:
    cfg = tiny_config("train.reward_success_bonus=0.5")
    episode, rewards, log = one_episode(root, cfg)
    steps = len(rewards)
    decided = [t for t in range(steps) if log[t][1] > (log[t - 1][1] if t else 0)]
    assert decided[0] == 0 and list(episode.decision_steps) == decided
    bounds = decided + [steps]
    explored = [log[t][0] for t in decided] + [log[steps - 1][0]]
    hand = []
    for k in range(len(decided)):
        geodesic = sum(rewards[bounds[k]:bounds[k + 1]])
        hand.append(0.1 * geodesic + 0.02 * (explored[k + 1] - explored[k]))
    if episode.result.success:
        hand[-1] += 0.5
    np.testing.assert_allclose(episode.rewards, hand, rtol=1e-5, atol=1e-6)
    # Independently of the steps: the geodesic terms add up to start minus final distance.
    assert episode.geodesic_m.sum() == pytest.approx(episode.result.start_distance_m - episode.result.dts, abs=1e-4)
    assert episode.stats.steps == steps <= MAX_STEPS
    assert episode.terminal == (steps < MAX_STEPS)  # only a STOP before the limit is terminal
    transitions = list(episode.transitions())
    assert len(transitions) == len(decided) and [t.done for t in transitions][:-1] == [False] * (len(decided) - 1)
    assert all(np.array_equal(t.next_obs, n.obs) for t, n in zip(transitions, transitions[1:]))


def test_seed_decisions_take_uniform_random_goals(root: Path) -> None:
    cfg = tiny_config()
    episode, _, _ = one_episode(root, cfg, random_decisions=2, seed=5)
    assert episode.random.tolist() == [True, True] + [False] * (episode.num_decisions - 2)
    g = torch.Generator().manual_seed(5)  # the policy's generator is seeded with the episode seed
    expected = [(torch.rand((1, 2), generator=g) * 2 - 1)[0].numpy() for _ in range(2)]
    np.testing.assert_array_equal(episode.actions[:2], np.stack(expected))
    learner = DrqLearner(resolve_config(tiny_config("drq.seed_decisions=5"), "drq"), 14)
    assert [s["random_decisions"] for s in learner.round_settings(0, 2)] == [3, 3]
    assert [s["random_decisions"] for s in learner.round_settings(4, 2)] == [1, 1]
    assert [s["random_decisions"] for s in learner.round_settings(9, 2)] == [0, 0]


def test_ppo_trains_end_to_end(root: Path, tmp_path: Path) -> None:
    cfg = tiny_config("train.total_frames=80", "train.eval_every_frames=0")
    result = train("semexp", cfg, tmp_path, **train_kwargs(root))
    rows = read_metrics(tmp_path / "metrics.csv")
    assert result.updates == rows[-1]["updates"] == len(rows) >= 1
    # The result's counters are the last row's, its files where the run wrote them.
    assert (result.frames, result.episodes, result.rounds) == (rows[-1]["frames"], rows[-1]["episodes"], rows[-1]["rounds"])
    assert result.frames >= 80 and result.paused_s == 0.0 and result.last_eval_frames == -1  # no periodic evaluation
    assert result.checkpoint == tmp_path / LAST_CHECKPOINT and result.learning_curve == tmp_path / "learning_curve.png"
    assert result.as_dict()["checkpoint"] == str(tmp_path / LAST_CHECKPOINT)  # JSON-ready
    assert all(r["value_loss"] is not None and r["critic_loss"] is None for r in rows)
    ckpt = read_checkpoint(tmp_path / LAST_CHECKPOINT)
    assert ckpt.kind == "semexp" and ckpt.replay_file is None and "policy" in ckpt.learner
    assert ckpt.learner["num_updates"] == len(rows)
    assert (tmp_path / "learning_curve.png").read_bytes()[:8] == PNG_MAGIC
    # It learnt: Adam took ppo_epochs x minibatches steps an update (the run's config says how
    # many minibatches its streams give), and the weights left the seeded initialisation.
    from objnav.train.ppo_trainer import PpoLearner

    run_cfg = resolve_config(cfg, "semexp")
    fresh = PpoLearner(run_cfg, policy_channels(run_cfg.mapping))
    steps_per_update = run_cfg.semexp.ppo_epochs * run_cfg.semexp.minibatches_for(run_cfg.train.workers)
    adam_steps = {int(v["step"]) for v in ckpt.learner["optimizer"]["state"].values()}
    assert adam_steps == {steps_per_update * len(rows)}, adam_steps
    moved = [name for name, w in fresh.policy.state_dict().items()
             if w.is_floating_point() and not torch.equal(w, ckpt.learner["policy"][name].to(w.dtype))]
    assert "critic.weight" in moved and "actor_mean.weight" in moved and "log_std" in moved, moved


def test_cli_train_errors(tmp_path: Path) -> None:
    from objnav.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["train", "--agent", "drq", "--out", str(tmp_path / "none"), "--resume"])
    assert result.exit_code == 2 and "nothing to resume" in result.output and "last.pt" in result.output
    result = runner.invoke(app, ["train", "--agent", "ppo", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "unknown agent 'ppo'" in result.output


def test_resume_config_and_stored_config_agree(drq_run: Path) -> None:
    ckpt = read_checkpoint(drq_run / LAST_CHECKPOINT)
    cfg = resolve_config(drq_config(FRAMES, f"train.eval_every_frames={HALF}", f"train.checkpoint_every_frames={HALF}"),
                         "drq")
    assert ckpt.config == to_dict(cfg)
    assert dataclasses.asdict(from_dict(type(cfg), ckpt.config)) == to_dict(cfg)


def test_exported_policy_is_small_and_acts_like_its_checkpoint(drq_run: Path, tmp_path: Path) -> None:
    from objnav.agents.learned import factory_from_checkpoint

    out = tmp_path / "policy.pt"
    doc = export_policy(drq_run / LAST_CHECKPOINT, out)
    assert doc["source"]["frames"] >= FRAMES
    assert out.stat().st_size < (drq_run / LAST_CHECKPOINT).stat().st_size / 2  # no critics, targets, optimisers
    full = factory_from_checkpoint("drq", drq_run / LAST_CHECKPOINT)
    small = factory_from_checkpoint("drq", out)
    assert small.in_channels == full.in_channels and small.train_config == full.train_config
    cells = full.training_config().mapping.local_cells
    maps = (torch.rand(3, full.in_channels, cells, cells, generator=torch.Generator().manual_seed(1)) > 0.7).float()
    goal = torch.tensor([0, 2, 5])
    assert torch.equal(full.policy().agent.act(maps, goal, sample=False), small.policy().agent.act(maps, goal, sample=False))
    with pytest.raises(CheckpointError, match=f"^{out}: a policy file .* not a training checkpoint"):
        export_policy(out, tmp_path / "again.pt")  # exported already


def test_an_evaluation_goes_on_with_the_same_weights_wherever_they_lie(root: Path, drq_run: Path,
                                                                        tmp_path: Path) -> None:
    """An evaluation begun from last.pt continues from the policy file exported from it in
    another folder (a new checkout, a committed policy.pt): run.json names the weights, not
    only the path. Other weights are another evaluation."""
    from objnav.checkpoints import atomic_save, load_file
    from objnav.eval.harness import EvalError, evaluate
    from objnav.eval.results import EpisodeLog

    cfg, out = drq_config(FRAMES), tmp_path / "eval"
    first = evaluate("drq", cfg, VAL_SPLIT, 1, 1, out, root=root, checkpoint=drq_run / LAST_CHECKPOINT, progress=False)
    records = EpisodeLog(out / "episodes.jsonl").read()
    (out / "summary.json").unlink()  # as an evaluation stopped before its summary
    moved = tmp_path / "elsewhere" / "policy.pt"
    export_policy(drq_run / LAST_CHECKPOINT, moved)
    again = evaluate("drq", cfg, VAL_SPLIT, 1, 1, out, root=root, checkpoint=moved, progress=False)
    assert EpisodeLog(out / "episodes.jsonl").read() == records  # kept, nothing run again
    assert again.success == first.success
    doc = load_file(moved)
    name = sorted(doc["policy_state"]["actor"])[0]
    doc["policy_state"]["actor"][name] = doc["policy_state"]["actor"][name] + 1.0
    other = tmp_path / "other.pt"
    atomic_save(doc, other)
    with pytest.raises(EvalError, match=r"holds another evaluation \(weights: "):
        evaluate("drq", cfg, VAL_SPLIT, 1, 1, out, root=root, checkpoint=other, progress=False)


def test_a_cpu_learner_beside_a_gpu_is_noted() -> None:
    assert "train.device=cuda" in device_notice("cpu", cuda_available=True)
    assert device_notice("cpu", cuda_available=False) is None
    assert device_notice("cuda", cuda_available=True) is None
