"""Training pipeline on a tiny split: runs, logs, checkpoints, exact resume, rewards, PPO, pools."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from objnav.agents.drq import DrqAgent
from objnav.agents.learned import build_policy
from objnav.agents.modular import ModularAgent
from objnav.config import from_dict, to_dict
from objnav.mapping.channels import EXPLORED
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import load_split
from objnav.task.env import ObjectNavEnv
from objnav.train.api import TrainError, resolve_config, train
from objnav.checkpoints import CheckpointError, export_policy, read_checkpoint
from objnav.train.checkpoint import LAST_CHECKPOINT, load_replay
from objnav.train.drq_trainer import DrqLearner
from objnav.train.episodes import StreamState, stream_episodes, stream_houses
from objnav.train.metrics_log import COLUMNS, read_metrics
from objnav.train.rollout import run_training_episode
from objnav.train.workers import InlinePool, LocalProcessPool, WorkerSpec, WorkUnit
from train_helpers import MAX_STEPS, TRAIN_SPLIT, VAL_SPLIT, RewardLog, tiny_config, train_kwargs

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

FRAMES = 160  # two rounds of two 40-step episodes (more when an episode STOPs early)
HALF = 80
LAG_FRAMES = 240  # three rounds or more
STREAMS = 2  # train.workers of the tiny config
SEED_DECISIONS = 4
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
VOLATILE = ("update_seconds", "seconds", "wall_s", "train_s", "collect_s")  # timings differ between runs


def drq_config(frames: int, *extra: str):
    return tiny_config(f"train.total_frames={frames}", f"drq.seed_decisions={SEED_DECISIONS}", *extra)


@pytest.fixture(scope="module")
def drq_run(root: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("drq_run")
    cfg = drq_config(FRAMES, f"train.eval_every_frames={HALF}", f"train.checkpoint_every_frames={HALF}")
    train("drq", cfg, out, **train_kwargs(root))
    return out


def assert_same(a, b, path: str = "") -> None:
    """Equal nested checkpoint values, tensors bit for bit; timings skipped."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for key in a:
            if key not in VOLATILE:
                assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b), path
    else:
        assert a == b, (path, a, b)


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
    if episode.info["success"]:
        hand[-1] += 0.5
    np.testing.assert_allclose(episode.rewards, hand, rtol=1e-5, atol=1e-6)
    # Independently of the steps: the geodesic terms add up to start minus final distance.
    assert episode.geodesic_m.sum() == pytest.approx(episode.info["start_distance"] - episode.info["dts"], abs=1e-4)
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
    summary = train("semexp", cfg, tmp_path, **train_kwargs(root))
    rows = read_metrics(tmp_path / "metrics.csv")
    assert summary["updates"] == rows[-1]["updates"] == len(rows) >= 1
    assert all(r["value_loss"] is not None and r["critic_loss"] is None for r in rows)
    ckpt = read_checkpoint(tmp_path / LAST_CHECKPOINT)
    assert ckpt.kind == "semexp" and ckpt.replay_file is None and "policy" in ckpt.learner
    assert ckpt.learner["num_updates"] == len(rows)
    assert (tmp_path / "learning_curve.png").read_bytes()[:8] == PNG_MAGIC


def test_process_pool_gives_the_inline_results(root: Path) -> None:
    cfg = resolve_config(tiny_config("task.max_episode_steps=15", "train.workers=1"), "drq")
    channels = policy_channels(cfg.mapping)
    houses = stream_houses([TRAIN_SPLIT.house_name(s) for s in TRAIN_SPLIT.house_seeds], 1)
    spec = WorkerSpec(cfg, "drq", channels, root / "scenes", stream_episodes(load_split(root, TRAIN_SPLIT), houses))
    weights = DrqAgent(cfg.drq, channels, seed=1)
    state = {"encoder": weights.encoder.state_dict(), "actor": weights.actor.state_dict()}
    unit = WorkUnit(0, StreamState.start(0, len(spec.stream_episodes[0]), 0), 1, state, random_decisions=1)
    results = []
    for pool in (InlinePool(spec), LocalProcessPool(spec, 1)):
        try:
            pool.submit(unit)
            results.append(pool.gather())
        finally:
            pool.close()
    (a,), (b,) = results
    assert a.frames == b.frames and a.stream_state == b.stream_state and a.stream_state.draws == 1
    for x, y in zip(a.episodes, b.episodes):
        for name in ("obs", "actions", "rewards", "random", "decision_steps"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))


class RecordingPool:
    """The real pool, keeping every unit it was handed."""

    def __init__(self, pool) -> None:
        self.pool, self.units = pool, []

    def submit(self, work) -> None:
        from objnav.train.schedule import frozen_state

        # A copy of the weights as handed out (the learner updates its tensors in place).
        self.units.append(dataclasses.replace(work, policy_state=frozen_state(work.policy_state)))
        self.pool.submit(work)

    def finished(self, wait: bool):
        return self.pool.finished(wait)

    def gather(self):
        return self.pool.gather()

    def close(self) -> None:
        self.pool.close()


class ShuffledPool:
    """The real inline pool, finishing units out of order: each wait runs every pending unit
    and hands back a seeded random non-empty subset of what it holds, as streams of uneven
    speed would (one stream a round ahead of the other, or both done at once)."""

    def __init__(self, pool, seed: int) -> None:
        self.pool, self.done, self.rng = pool, [], np.random.default_rng(seed)

    def submit(self, work) -> None:
        self.pool.submit(work)

    def finished(self, wait: bool):
        self.done += self.pool.gather()
        if not self.done or not wait:
            return []
        order = self.rng.permutation(len(self.done))
        keep = order[: int(self.rng.integers(1, len(self.done) + 1))]
        out = [self.done[i] for i in sorted(keep)]
        self.done = [r for i, r in enumerate(self.done) if i not in set(keep)]
        return out

    def gather(self):
        return self.pool.gather()

    def close(self) -> None:
        self.pool.close()


def wrapped_pool(monkeypatch, wrap):
    """Make every training run's pool ``wrap(real pool)``; returns the list of wrapped pools."""
    import objnav.train.api as api

    pools = []
    real = api.make_pool

    def make(*args):
        pools.append(wrap(real(*args)))
        return pools[-1]

    monkeypatch.setattr(api, "make_pool", make)
    return pools


def rounds_of_units(root: Path, out: Path, monkeypatch, *extra: str) -> tuple[list, list]:
    """Train LAG_FRAMES with a recording pool: (per stream its units in round order, metrics rows)."""
    pools = wrapped_pool(monkeypatch, RecordingPool)
    train("drq", drq_config(LAG_FRAMES, "train.eval_every_frames=0", *extra), out, plot=False, **train_kwargs(root))
    units = pools[0].units
    return [[u for u in units if u.stream == s] for s in range(STREAMS)], read_metrics(out / "metrics.csv")


def test_actor_lag_sets_the_weights_each_round_acts_with(root: Path, tmp_path: Path, monkeypatch) -> None:
    """Round k acts with the learner's weights after k rounds (lag 0) or k - 1 (lag 1)."""
    runs = {lag: rounds_of_units(root, tmp_path / str(lag), monkeypatch, f"drq.actor_lag_rounds={lag}")
            for lag in (0, 1)}
    for lag, (per_stream, rows) in runs.items():
        assert len(rows) >= 3
        updates = [0] + [r["updates"] for r in rows]
        # The learner's version after k rounds: one more for every round that ran updates.
        version_after = np.cumsum([0] + [int(b > a) for a, b in zip(updates, updates[1:])])
        for s, units in enumerate(per_stream):
            # Each round's unit starts where the stream's last one ended, and at most one
            # unit per stream goes out beyond the budget (lag 1: a stream runs ahead).
            assert len(rows) <= len(units) <= len(rows) + lag, (lag, s)
            assert [u.stream_state.draws for u in units] == sorted({u.stream_state.draws for u in units})
            for k, unit in enumerate(units):
                assert unit.policy_version == version_after[max(0, k - lag)], (lag, s, k)
    # Both runs learn the same first round, so the lagged run's third round acts with the
    # weights the in-step run's second round did (and its second with the initial ones).
    (sync, sync_rows), (lagged, _) = runs[0], runs[1]
    assert sync_rows[0]["updates"] > 0
    changed = 0
    for name, weights in sync[0][1].policy_state.items():
        for key, value in weights.items():
            assert torch.equal(lagged[0][2].policy_state[name][key], value), (name, key)
            assert torch.equal(lagged[0][1].policy_state[name][key], sync[0][0].policy_state[name][key])
            changed += not torch.equal(value, sync[0][0].policy_state[name][key])
    assert changed  # round 1's updates did move the weights
    # Lagged, stopped half-way and resumed: the same run (the next round's weights are saved).
    out = tmp_path / "resumed"
    lag = "drq.actor_lag_rounds=1"
    train("drq", drq_config(HALF, "train.eval_every_frames=0", lag), out, plot=False, **train_kwargs(root))
    train("drq", drq_config(LAG_FRAMES, "train.eval_every_frames=0", lag), out, resume=True, plot=False,
          **train_kwargs(root))
    rows, full = read_metrics(out / "metrics.csv"), runs[1][1]
    for key in ("frames", "decisions", "updates", "train_return", "critic_loss"):
        assert [r[key] for r in rows] == [r[key] for r in full], key
    a, b = read_checkpoint(tmp_path / "1" / LAST_CHECKPOINT), read_checkpoint(out / LAST_CHECKPOINT)
    assert a.acting is not None and a.acting["decisions"] < a.counters["decisions"]
    for key in ("learner", "streams", "acting"):
        assert_same(getattr(a, key), getattr(b, key), key)


def assert_same_runs(a_dir: Path, b_dir: Path) -> None:
    """Two run folders hold the same run: metrics rows and checkpoints, bit for bit (timings aside)."""
    rows = [read_metrics(d / "metrics.csv") for d in (a_dir, b_dir)]
    for key in ("frames", "decisions", "updates", "train_return", "critic_loss", "alpha"):
        assert [r[key] for r in rows[0]] == [r[key] for r in rows[1]], key
    a, b = (read_checkpoint(d / LAST_CHECKPOINT) for d in (a_dir, b_dir))
    for key in ("learner", "learner_extra", "streams", "acting", "recent"):
        assert_same(getattr(a, key), getattr(b, key), key)


def test_lagged_run_does_not_depend_on_which_stream_finishes_first(root: Path, tmp_path: Path, monkeypatch) -> None:
    """Streams finishing out of order and running a round ahead (lag 1): the run is the in-order one."""
    lag = "drq.actor_lag_rounds=1"
    train("drq", drq_config(LAG_FRAMES, "train.eval_every_frames=0", lag), tmp_path / "in_order", plot=False,
          **train_kwargs(root))
    pools = wrapped_pool(monkeypatch, lambda pool: ShuffledPool(pool, seed=5))
    train("drq", drq_config(LAG_FRAMES, "train.eval_every_frames=0", lag), tmp_path / "shuffled", plot=False,
          **train_kwargs(root))
    assert pools and pools[0].rng.bit_generator.state != np.random.default_rng(5).bit_generator.state
    assert_same_runs(tmp_path / "in_order", tmp_path / "shuffled")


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
    with pytest.raises(CheckpointError, match="not an objnav training checkpoint"):
        export_policy(out, tmp_path / "again.pt")  # a policy file is not a training checkpoint


def test_two_streams_on_one_process_give_the_inline_run(root: Path, tmp_path: Path) -> None:
    """``train.processes`` below the streams: units wait for the free process; same run bit for bit."""
    lag = "drq.actor_lag_rounds=1"
    runs = {"inline": (), "shared": ("train.pool=process", "train.processes=1")}
    for name, extra in runs.items():
        train("drq", drq_config(LAG_FRAMES, "train.eval_every_frames=0", lag, *extra), tmp_path / name, plot=False,
              **train_kwargs(root))
    assert_same_runs(*(tmp_path / name for name in runs))


def test_resume_may_change_the_processes_but_not_the_streams() -> None:
    from objnav.config import to_dict
    from objnav.train.api import config_differences

    base = to_dict(tiny_config())
    assert config_differences(base, to_dict(tiny_config("train.processes=1", "train.pool=process"))) == []
    changed = config_differences(base, to_dict(tiny_config("train.workers=1")))
    assert len(changed) == 1 and changed[0].startswith("train.workers")
