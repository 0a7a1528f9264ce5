"""How a training run's work reaches its workers, and why the run never depends on it.

Pools (inline, processes), the actor lag (which weights each round acts with), streams
finishing out of order, and streams sharing fewer processes: each case trains for real and
compares with the plain in-order run, bit for bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.agents.drq import DrqAgent
from objnav.checkpoints import read_checkpoint
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import load_split
from objnav.train.api import resolve_config, train
from objnav.train.checkpoint import LAST_CHECKPOINT
from objnav.train.episodes import StreamState, stream_episodes, stream_houses
from objnav.train.metrics_log import read_metrics
from objnav.train.workers import (
    InlinePool, LocalProcessPool, WorkerSpec, WorkUnit, weights_by_value, weights_from_value,
)
from train_helpers import (
    HALF, LAG_FRAMES, STREAMS, TRAIN_SPLIT, VAL_SPLIT, assert_same, drq_config, tiny_config, train_kwargs,
)

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")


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


def test_weights_cross_the_process_queue_by_value() -> None:
    """A tensor on a multiprocessing queue would go by a shared-memory file descriptor that the
    receiver fetches from the sender's resource-sharer thread (a worker killed meanwhile leaves
    a traceback in the log); the pool's units carry bytes instead, which load to the same bits."""
    from multiprocessing.reduction import ForkingPickler

    agent = DrqAgent(tiny_config().drq, 4, seed=3)
    state = {"encoder": agent.encoder.state_dict(), "actor": agent.actor.state_dict()}
    assert b"rebuild_storage_fd" in bytes(ForkingPickler.dumps(state))  # what the bytes avoid
    unit = WorkUnit(0, StreamState.start(0, 3, 0), 2, weights_by_value(state))
    sent = bytes(ForkingPickler.dumps(unit))
    assert b"rebuild_storage_fd" not in sent and b"resource_sharer" not in sent
    back = weights_from_value(ForkingPickler.loads(sent)).policy_state
    for part in state:
        assert back[part].keys() == state[part].keys()
        for name, tensor in state[part].items():
            assert torch.equal(back[part][name], tensor) and back[part][name].dtype == tensor.dtype
    assert weights_by_value(None) is None and weights_from_value(dataclasses.replace(unit, policy_state=None)).policy_state is None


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
    for key in ("learner", "learner_extra", "streams", "acting", "recent", "rng"):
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
