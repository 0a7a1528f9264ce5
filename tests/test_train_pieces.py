"""Training's pieces without an env: the learner's checkpoint and replay files, stream
sequences, house selection, PPO storage, the train config section and the metrics log."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.checkpoints import read_checkpoint
from objnav.train.api import resolve_config
from objnav.train.checkpoint import LAST_CHECKPOINT, load_replay
from objnav.train.config import load_config
from objnav.train.drq_trainer import DrqLearner
from objnav.train.episodes import StreamState, stream_houses
from objnav.train.metrics_log import COLUMNS, read_metrics
from train_helpers import synthetic_episode, tiny_config

pytestmark = pytest.mark.usefixtures("one_thread")


def small_learner(*extra: str) -> DrqLearner:
    return DrqLearner(resolve_config(tiny_config("drq.seed_decisions=0", *extra), "drq"), 3)


def test_checkpoint_round_trip_gives_identical_next_actions_and_updates(tmp_path: Path) -> None:
    from objnav.train.loop import TrainingLoop

    learner = small_learner()
    learner.learn([synthetic_episode(3, 30, 6, seed=s) for s in range(2)], 0)
    assert learner.updates == 12 - 4 and len(learner.replay) == 12
    streams = [StreamState.start(0, 5, 0)]
    loop = TrainingLoop(learner.cfg, learner, None, streams, tmp_path, 3, ["h"], None, progress=False)
    loop.checkpoint()
    again = small_learner()
    fresh = TrainingLoop(learner.cfg, again, None, [StreamState.start(0, 5, 0)], tmp_path, 3, ["h"], None, False)
    fresh.restore(read_checkpoint(tmp_path / LAST_CHECKPOINT), notice=lambda s: None)
    maps = (torch.rand(2, 3, 120, 120, generator=torch.Generator().manual_seed(0)) > 0.7).float()
    goal = torch.tensor([1, 4])
    assert torch.equal(learner.agent.act(maps, goal, sample=True), again.agent.act(maps, goal, sample=True))
    assert torch.equal(learner.agent.act(maps, goal, sample=False), again.agent.act(maps, goal, sample=False))
    more = [synthetic_episode(3, 30, 3, seed=9, terminal=True)]
    assert learner.learn(more, 12) == again.learn(more, 12)
    for x, y in zip(learner.agent.critic.parameters(), again.agent.critic.parameters()):
        assert torch.equal(x, y)
    assert again.version == learner.version and again.updates == learner.updates == 11


def test_replay_file_holds_only_the_written_slots(tmp_path: Path) -> None:
    from objnav.train.checkpoint import save_replay

    learner = small_learner()
    learner.learn([synthetic_episode(3, 30, 5, seed=1)], 0)
    path = save_replay(learner.replay, tmp_path, 50)
    state = torch.load(path, weights_only=True)["replay"]
    assert state["used_slots"] == 6 and state["bits"].shape[0] == 6 < learner.replay.num_slots
    again = small_learner()
    load_replay(again.replay, path, 50)
    for key, value in learner.replay.state_dict().items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, again.replay.state_dict()[key], err_msg=key)
    with pytest.raises(ValueError, match="saved at 50 frames"):
        load_replay(small_learner().replay, path, 60)


def test_stream_sequence_is_seeded_reshuffled_and_resumable() -> None:
    state = StreamState.start(1, 4, run_seed=3)
    draws = [state.next_episode() for _ in range(8)]
    first, second = [i for i, _ in draws[:4]], [i for i, _ in draws[4:]]
    assert sorted(first) == sorted(second) == [0, 1, 2, 3]  # every pass is a permutation
    assert len({s for _, s in draws}) == 8  # a new seed for every draw
    copy = StreamState.from_dict(StreamState.start(1, 4, run_seed=3).as_dict())
    assert [copy.next_episode() for _ in range(8)] == draws
    resumed = StreamState.from_dict(state.as_dict())
    assert [resumed.next_episode() for _ in range(4)] == [state.next_episode() for _ in range(4)]
    other = StreamState.start(0, 4, run_seed=3)
    assert [other.next_episode()[1] for _ in range(8)] != [s for _, s in draws]


def test_house_selection() -> None:
    from objnav.task.dataset import DEFAULT_SPLITS
    from objnav.train.episodes import TrainDataError, select_houses

    spec = DEFAULT_SPLITS["train"]
    names = sorted(spec.house_name(s) for s in spec.house_seeds)
    base = tiny_config().train
    assert select_houses(spec, base) == names and len(names) == 25
    ten = select_houses(spec, dataclasses.replace(base, houses=10, houses_seed=0))
    assert len(ten) == len(set(ten)) == 10 and set(ten) <= set(names)
    assert ten == select_houses(spec, dataclasses.replace(base, houses=10, houses_seed=0))
    assert ten != select_houses(spec, dataclasses.replace(base, houses=10, houses_seed=1))
    assert select_houses(spec, dataclasses.replace(base, houses=("house_100004", "house_100001"))) == \
        ["house_100001", "house_100004"]
    with pytest.raises(TrainDataError, match="house_999999"):
        select_houses(spec, dataclasses.replace(base, houses=("house_999999",)))
    with pytest.raises(TrainDataError, match="26"):
        select_houses(spec, dataclasses.replace(base, houses=26))
    with pytest.raises(TrainDataError, match="train.workers=3"):
        stream_houses(["a", "b"], 3)
    assert stream_houses(["a", "b", "c"], 2) == [["a", "c"], ["b"]]


def test_ppo_storage_masks_and_bootstraps_only_cut_episodes() -> None:
    from objnav.train.ppo_trainer import fill_storage

    gamma = 0.9
    cut, stopped = synthetic_episode(2, 16, 3, seed=0), synthetic_episode(2, 16, 2, seed=1, terminal=True)
    storage = fill_storage([cut, stopped], "uint8", gamma)
    assert storage.num_steps == 5 and storage.masks[1:, 0].tolist() == [1, 1, 0, 1, 0]
    expected = list(cut.rewards) + list(stopped.rewards)
    expected[2] += gamma * cut.values[3]  # cut by the step limit: bootstrap from V(s_T)
    np.testing.assert_allclose(storage.rewards[:, 0].numpy(), expected, rtol=1e-6)
    assert torch.equal(storage.obs[3, 0], torch.from_numpy(stopped.obs[0]))  # the next episode's first map
    assert storage.orientations[3, 0] == stopped.orientations[0] and storage.goals[3, 0] == stopped.goal
    storage.compute_returns(torch.zeros(1), gamma, 0.95, False)
    ret = storage.returns[:5, 0].numpy()
    assert ret[4] == pytest.approx(expected[4]) and ret[3] == pytest.approx(expected[3] + gamma * expected[4])
    assert ret[2] == pytest.approx(expected[2])


def test_train_section_is_strict_and_typed() -> None:
    from objnav.config import ConfigError

    assert tiny_config("train.houses=10").train.houses == 10
    assert tiny_config("train.houses=[house_900301]").train.houses == ("house_900301",)
    assert tiny_config().train.houses == "all"
    for bad, key in (("train.houses=true", "train.houses"), ("train.houses=some", "train.houses"),
                     ("train.pool=threads", "train.pool"), ("train.total_frames=0", "train.total_frames"),
                     ("train.device=tpu", "train.device"), ("train.frames=5", "train.frames")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            tiny_config(bad)
    paper = load_config("paper")
    assert paper.train.total_frames == 1_000_000 and paper.drq.input_size == 240 and paper.drq.first_stride == 1
    cpu = load_config("cpu")
    assert (cpu.drq.input_size, cpu.drq.crop_size, cpu.drq.first_stride) == (60, 52, 2)
    assert cpu.train.houses == paper.train.houses == 10


def test_metrics_log_falls_back_to_csv_with_one_notice(tmp_path: Path) -> None:
    from objnav.train.metrics_log import MetricsLog

    notices: list[str] = []
    log = MetricsLog(tmp_path, notice=notices.append)
    log.append({"frames": 10, "decisions": 1, "critic_loss": 0.5})
    with pytest.raises(KeyError, match="critic_lost"):
        log.append({"frames": 20, "critic_lost": 0.5})
    assert (log.writer is None) == (len(notices) == 1)  # a notice exactly when tensorboard is missing
    log.close()
    rows = read_metrics(tmp_path / "metrics.csv")
    assert rows == [{**{k: None for k in COLUMNS}, "frames": 10, "decisions": 1, "critic_loss": 0.5}]


def test_training_summary_by_quarter_of_frames() -> None:
    from objnav.train.metrics_log import summarize_training

    # 8 rounds of 100 frames: quarters end at 200, 400, 600 and 800 frames.
    success = [0.0, 1.0, None, 0.5, 0.2, 0.4, 1.0, 1.0]
    rows = [{"frames": 100 * (i + 1), "updates": 3 * (i + 1), "wall_s": 2.0 * (i + 1), "train_success": s}
            for i, s in enumerate(success)]
    t = summarize_training(rows)
    assert (t.frames, t.updates, t.wall_s) == (800, 24, 16.0)
    assert t.frames_per_s == 50.0
    assert t.success_by_quarter == pytest.approx((0.5, 0.5, 0.3, 1.0))
    assert summarize_training(rows[:1]).success_by_quarter == (None, None, None, 0.0)
    assert summarize_training([]) is None
    # Uneven rounds: a row goes to quarter ceil(4 * frames / 800) - 1 (ends 200/400/600/800 frames, an end inclusive)
    # and a quarter reads the mean of its rows, not its last row nor the rows split into four by count.
    uneven = [{"frames": f, "train_success": s} for f, s in ((100, 0.0), (150, 1.0), (200, 1.0), (300, 0.0),
                                                              (700, 1.0), (800, 0.5))]
    u = summarize_training(uneven)
    assert (u.frames, u.updates, u.wall_s) == (800, 0, 0.0)  # the last row's frames; no updates or wall_s logged
    # q1: 100, 150, 200 -> (0 + 1 + 1) / 3; q2: 300 -> 0; q3: no row in (400, 600]; q4: 700, 800 -> (1 + 0.5) / 2
    assert u.success_by_quarter[2] is None
    assert u.success_by_quarter == pytest.approx((2 / 3, 0.0, None, 0.75))
