"""Replay buffer: exact storage, consistent (s, s') pairs across episode ends and wrap-around,
deterministic sampling, and the memory it reports equals the memory of its layout."""

import math

import numpy as np
import pytest
import torch

from objnav.agents.replay import ReplayBuffer

SHAPE = (2, 4, 4)  # 32 binary cells: room for a frame id in binary


def _frame(frame_id: int) -> np.ndarray:
    """An observation whose 32 binary cells spell ``frame_id``."""
    bits = (frame_id >> np.arange(32)) & 1
    return bits.reshape(SHAPE).astype(np.float32)


def _frame_id(obs: torch.Tensor) -> int:
    bits = obs.reshape(-1).numpy().round().astype(np.int64)
    return int((bits << np.arange(32)).sum())


NUM_GOALS = 6


def _changing_goal(frame_id: int) -> int:
    """A goal that differs between consecutive frames (a relabelled or switched target)."""
    return frame_id % NUM_GOALS


def _fill(buf: ReplayBuffer, episodes: list[int], first_id: int = 0, stream: int = 0,
          goal_changes: bool = False) -> dict[int, tuple]:
    """Episodes of the given lengths; frame ids count up; returns id -> (next id, terminal, goal,
    next goal). The goal is the episode's, or with ``goal_changes`` the frame's ``_changing_goal``."""
    expected = {}
    fid = first_id
    for ep, length in enumerate(episodes):
        goal_of = _changing_goal if goal_changes else (lambda _, g=ep % NUM_GOALS: g)
        buf.start_episode(_frame(fid), goal=goal_of(fid), stream=stream)
        for t in range(length):
            terminal = t == length - 1 and ep % 2 == 0  # odd episodes end by the step limit
            buf.add([fid / 1e4, -fid / 1e4], float(fid), _frame(fid + 1), goal_of(fid + 1), terminal, stream=stream)
            expected[fid] = (fid + 1, terminal, goal_of(fid), goal_of(fid + 1))
            fid += 1
        fid += 1  # the final observation starts no transition
    return expected


def _check_pairs(buf: ReplayBuffer, expected: dict[int, tuple], draws: int = 400) -> set[int]:
    batch = buf.sample(draws)
    seen = set()
    for i in range(draws):
        fid = _frame_id(batch.obs[i])
        nxt, terminal, goal, next_goal = expected[fid]
        assert _frame_id(batch.next_obs[i]) == nxt
        assert batch.not_done[i].item() == (0.0 if terminal else 1.0)
        assert batch.reward[i].item() == float(fid)
        np.testing.assert_allclose(batch.action[i].numpy(), [fid / 1e4, -fid / 1e4], rtol=1e-6)
        assert batch.goal[i].item() == goal and batch.next_goal[i].item() == next_goal
        seen.add(fid)
    return seen


def test_pairs_are_consistent_across_episode_boundaries() -> None:
    buf = ReplayBuffer(100, SHAPE, verbose=False)
    expected = _fill(buf, [5, 3, 7, 1])
    assert len(buf) == 16
    seen = _check_pairs(buf, expected)
    assert seen == set(expected)  # every transition is reachable, none invented


def test_wrap_around_drops_broken_pairs_and_keeps_the_rest() -> None:
    buf = ReplayBuffer(20, SHAPE, extra_frames=3, verbose=False)  # 23 slots
    expected = _fill(buf, [6, 4, 9, 5, 7, 3, 8])
    assert len(buf) <= 20
    seen = _check_pairs(buf, expected, draws=600)
    # The newest transitions survive; the very oldest ones were overwritten.
    newest = sorted(expected)[-15:]
    assert set(newest) <= seen and min(expected) not in seen


def test_next_goal_is_the_goal_stored_with_the_next_observation() -> None:
    """g' belongs to s', not to s: with the goal changing every step the two always differ."""
    buf = ReplayBuffer(100, SHAPE, verbose=False)
    expected = _fill(buf, [5, 3, 7, 1], goal_changes=True)
    assert all(goal != next_goal for _, _, goal, next_goal in expected.values())
    assert _check_pairs(buf, expected) == set(expected)
    wrapped = ReplayBuffer(20, SHAPE, extra_frames=3, verbose=False)
    expected = _fill(wrapped, [6, 4, 9, 5, 7, 3, 8], goal_changes=True)
    assert len(_check_pairs(wrapped, expected, draws=600)) >= 15


def test_interleaved_streams_keep_their_own_successors() -> None:
    buf = ReplayBuffer(200, SHAPE, verbose=False)
    buf.start_episode(_frame(1000), 0, stream=0)
    buf.start_episode(_frame(2000), 3, stream=1)
    expected = {}
    for t in range(10):
        for stream, base in ((0, 1000), (1, 2000)):
            goal = 3 * stream + t % 3  # per stream 0, 1, 2, 0, ... or 3, 4, 5, 3, ...
            next_goal = 3 * stream + (t + 1) % 3
            buf.add([0.0, 0.0], float(base + t), _frame(base + t + 1), next_goal, False, stream=stream)
            expected[base + t] = (base + t + 1, goal, next_goal)
    batch = buf.sample(200)
    for i in range(200):
        fid = _frame_id(batch.obs[i])
        nxt, goal, next_goal = expected[fid]
        assert _frame_id(batch.next_obs[i]) == nxt
        assert batch.goal[i].item() == goal and batch.next_goal[i].item() == next_goal


def test_binary_channels_round_trip_exactly_and_fractional_ones_to_a_255th() -> None:
    rng = np.random.default_rng(0)
    obs = (rng.random((3, 8, 8)) > 0.5).astype(np.float32)
    obs[1] = rng.random((8, 8))  # a fractional channel
    buf = ReplayBuffer(4, (3, 8, 8), fractional_channels=(1,), verbose=False)
    buf.start_episode(obs, 2)
    buf.add([0.5, -0.5], 1.0, obs[::-1].copy(), 2, True)
    batch = buf.sample(1)
    np.testing.assert_array_equal(batch.obs[0, [0, 2]].numpy(), obs[[0, 2]])
    assert np.abs(batch.obs[0, 1].numpy() - obs[1]).max() <= 0.5 / 255 + 1e-7
    np.testing.assert_array_equal(batch.next_obs[0, 0].numpy(), obs[2])


def test_sampling_is_deterministic_and_survives_a_state_dict_round_trip() -> None:
    a, b = (ReplayBuffer(50, SHAPE, seed=3, verbose=False) for _ in range(2))
    for buf in (a, b):
        _fill(buf, [4, 6, 5])
    torch.testing.assert_close(a.sample(16).obs, b.sample(16).obs)
    c = ReplayBuffer(50, SHAPE, seed=99, verbose=False)
    c.load_state_dict(a.state_dict())
    first, second = a.sample(16), c.sample(16)
    torch.testing.assert_close(first.obs, second.obs)
    torch.testing.assert_close(first.next_obs, second.next_obs)
    with pytest.raises(ValueError, match="layout"):
        ReplayBuffer(50, (3, 4, 4), verbose=False).load_state_dict(a.state_dict())


def test_memory_at_paper_capacity_matches_the_layout_and_fits_4_gb(capsys: pytest.CaptureFixture) -> None:
    shape = (11, 240, 240)  # 8 map channels + current/past location + goal channel
    buf = ReplayBuffer(40000, shape)  # pages untouched: preallocated but not resident
    slots = 40000 + 40000 // 20
    obs_bytes = math.ceil(11 * 240 * 240 / 8)  # one bit per cell
    meta = 1 + 2 * 4 + 4 + 1 + 1 + 3 * 8  # goal, action, reward, terminal, valid, 3 indices
    assert buf.nbytes == slots * (obs_bytes + meta) == ReplayBuffer.estimate_nbytes(40000, shape)
    assert buf.nbytes < 4e9
    report = capsys.readouterr().out
    assert "capacity 40000" in report and f"{buf.nbytes / 1e9:.3f} GB" in report


def test_bad_use_is_a_clear_error() -> None:
    buf = ReplayBuffer(10, SHAPE, verbose=False)
    with pytest.raises(RuntimeError, match="start_episode"):
        buf.add([0, 0], 0.0, _frame(1), 0, False)
    with pytest.raises(ValueError, match="shape"):
        buf.start_episode(np.zeros((3, 4, 4)), 0)
    with pytest.raises(RuntimeError, match="empty"):
        buf.sample(1)
