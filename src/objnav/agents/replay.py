"""Replay buffer of DrQ transitions (s, a, r, s', g, g', done), compact enough for 40000.

Storage choices (why it fits: 10 channels of 240 x 240 as float32, with s and s' stored
apart, would take 184 GB at 40000 transitions; here they take 3.0 GB, 11 channels 3.3 GB;
at 240 x 240 up to 13 channels stay under 4 GB):

- Each observation is stored once. A transition lives in the slot of its observation s
  and points at the slot of s' (``next_slot``); within an episode s' is the next
  transition's s, so consecutive transitions share it. An episode's final observation
  takes a slot that starts no transition, hence ``capacity + extra_frames`` slots
  (default extra: one per 20-decision episode, the paper's 500 steps / 25).
- Channels are binary maps: stored as one bit per cell (``np.packbits`` of x >= 0.5).
  Channels named in ``fractional_channels`` are stored as uint8, round(255 x) instead.
- Slots are written in arrival order as a ring. Overwriting a slot drops the transition
  that starts there and the one whose s' it was, so a sampled (s, s') pair is always
  consistent. Several env workers interleave through ``stream`` ids.
- Everything is preallocated; sampling is uniform over live transitions, from a seeded
  ``numpy`` generator (deterministic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from objnav.agents.drq_config import ACTION_DIM

EPISODES_PER_CAPACITY_DIVISOR = 20  # default extra slots: one per 20-decision episode
BINARY_THRESHOLD = 0.5
UINT8_MAX = 255
_NO_SLOT = -1
_SLOT_ARRAYS = ("bits", "frac", "goal", "action", "reward", "terminal", "next_slot", "valid", "pointed_by", "write_id")


@dataclass
class ReplayBatch:
    """A sampled mini-batch as float32/long tensors; ``not_done`` is 0 where s' is terminal."""

    obs: Tensor  # (B, C, H, W) in [0, 1]
    action: Tensor  # (B, A)
    reward: Tensor  # (B,)
    next_obs: Tensor  # (B, C, H, W)
    goal: Tensor  # (B,) long
    next_goal: Tensor  # (B,) long
    not_done: Tensor  # (B,)

    def to(self, device: torch.device | str) -> "ReplayBatch":
        return ReplayBatch(**{k: v.to(device) for k, v in vars(self).items()})


def _frame_bytes(obs_shape: tuple[int, int, int], fractional: tuple[int, ...]) -> tuple[int, int]:
    c, h, w = obs_shape
    return math.ceil((c - len(fractional)) * h * w / 8), len(fractional) * h * w


class ReplayBuffer:
    """Ring of observation slots holding up to ``capacity`` transitions (see module doc)."""

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, int, int],
        action_dim: int = ACTION_DIM,
        fractional_channels: tuple[int, ...] = (),
        extra_frames: int | None = None,
        seed: int = 0,
        verbose: bool = True,
    ) -> None:
        c, h, w = obs_shape
        if capacity <= 0:
            raise ValueError(f"replay capacity must be positive, got {capacity}")
        if any(not 0 <= ch < c for ch in fractional_channels) or len(set(fractional_channels)) != len(
            fractional_channels
        ):
            raise ValueError(f"fractional_channels {fractional_channels} must be distinct indices < {c}")
        self.capacity = capacity
        self.obs_shape = (c, h, w)
        self.action_dim = action_dim
        self.fractional = tuple(sorted(fractional_channels))
        self.binary = tuple(ch for ch in range(c) if ch not in self.fractional)
        extra = capacity // EPISODES_PER_CAPACITY_DIVISOR if extra_frames is None else extra_frames
        self.num_slots = capacity + max(extra, 1)
        bit_bytes, frac_bytes = _frame_bytes(self.obs_shape, self.fractional)
        n = self.num_slots
        self.bits = np.zeros((n, bit_bytes), np.uint8)
        self.frac = np.zeros((n, len(self.fractional), h, w), np.uint8)
        self.goal = np.zeros(n, np.int8)
        self.action = np.zeros((n, action_dim), np.float32)
        self.reward = np.zeros(n, np.float32)
        self.terminal = np.zeros(n, bool)
        self.next_slot = np.full(n, _NO_SLOT, np.int64)
        self.valid = np.zeros(n, bool)
        self.pointed_by = np.full(n, _NO_SLOT, np.int64)  # the slot whose s' this slot is
        self.write_id = np.full(n, _NO_SLOT, np.int64)  # global write counter at last write
        self.cursor = 0
        self.writes = 0
        self.num_valid = 0
        self.pending: dict[int, tuple[int, int]] = {}  # stream -> (slot, write_id) of its s
        self.rng = np.random.default_rng(seed)
        if verbose:
            print(self.memory_report())

    # ------------------------------------------------------------------ memory
    @staticmethod
    def estimate_nbytes(
        capacity: int,
        obs_shape: tuple[int, int, int],
        action_dim: int = ACTION_DIM,
        fractional_channels: tuple[int, ...] = (),
        extra_frames: int | None = None,
    ) -> int:
        """Bytes the buffer allocates, computed from the layout without allocating it."""
        extra = capacity // EPISODES_PER_CAPACITY_DIVISOR if extra_frames is None else extra_frames
        slots = capacity + max(extra, 1)
        bit_bytes, frac_bytes = _frame_bytes(obs_shape, tuple(fractional_channels))
        # goal int8, action float32, reward float32, terminal + valid bool, 3 int64 indices
        per_slot = bit_bytes + frac_bytes + 1 + 4 * action_dim + 4 + 2 + 3 * 8
        return slots * per_slot

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, name).nbytes for name in _SLOT_ARRAYS)

    def memory_report(self) -> str:
        per = self.nbytes / self.capacity
        return (
            f"replay: capacity {self.capacity} transitions ({self.num_slots} observation slots), "
            f"obs {self.obs_shape} as {len(self.binary)} bit + {len(self.fractional)} uint8 channels, "
            f"{per / 1e3:.1f} kB per transition, {self.nbytes / 1e9:.3f} GB total"
        )

    # ------------------------------------------------------------------ writing
    def _encode(self, obs: np.ndarray | Tensor, slot: int) -> None:
        x = obs.detach().cpu().numpy() if isinstance(obs, Tensor) else np.asarray(obs)
        if x.shape != self.obs_shape:
            raise ValueError(f"replay: observation shape {x.shape} != {self.obs_shape}")
        self.bits[slot] = np.packbits((x[list(self.binary)] >= BINARY_THRESHOLD).reshape(-1))
        if self.fractional:
            self.frac[slot] = np.rint(np.clip(x[list(self.fractional)], 0.0, 1.0) * UINT8_MAX)

    def _invalidate(self, slot: int) -> None:
        if self.valid[slot]:
            self.valid[slot] = False
            self.num_valid -= 1
            nxt = self.next_slot[slot]
            if self.pointed_by[nxt] == slot:
                self.pointed_by[nxt] = _NO_SLOT
        self.next_slot[slot] = _NO_SLOT

    def _write_frame(self, obs: np.ndarray | Tensor, goal: int) -> tuple[int, int]:
        if not 0 <= int(goal) <= np.iinfo(np.int8).max:
            raise ValueError(f"replay: goal category {goal} out of range")
        slot = self.cursor
        self._invalidate(slot)  # the transition starting here loses its s
        prev = self.pointed_by[slot]
        if prev != _NO_SLOT:  # ... and the one ending here loses its s'
            self._invalidate(prev)
        self.pointed_by[slot] = _NO_SLOT
        self._encode(obs, slot)
        self.goal[slot] = int(goal)
        self.write_id[slot] = self.writes
        self.writes += 1
        self.cursor = (slot + 1) % self.num_slots
        return slot, int(self.write_id[slot])

    def start_episode(self, obs: np.ndarray | Tensor, goal: int, stream: int = 0) -> None:
        """Store an episode's first observation s_0 (with goal g) for ``stream``."""
        self.pending[stream] = self._write_frame(obs, goal)

    def add(
        self,
        action: np.ndarray | Tensor,
        reward: float,
        next_obs: np.ndarray | Tensor,
        next_goal: int,
        terminal: bool,
        stream: int = 0,
    ) -> None:
        """Add (s, a, r, s', g, g', terminal) where s, g are ``stream``'s last observation.

        ``terminal`` stops bootstrapping (not_done = 0); an episode cut by the step limit
        is not terminal. After an episode ends, call :meth:`start_episode` again.
        """
        if stream not in self.pending:
            raise RuntimeError(f"replay: stream {stream} has no current observation; call start_episode first")
        slot, wid = self.pending[stream]
        nxt, nwid = self._write_frame(next_obs, next_goal)
        self.pending[stream] = (nxt, nwid)
        if self.write_id[slot] != wid:  # s was overwritten meanwhile (tiny buffers only)
            return
        a = action.detach().cpu().numpy() if isinstance(action, Tensor) else np.asarray(action)
        self.action[slot] = a.reshape(self.action_dim)
        self.reward[slot] = float(reward)
        self.terminal[slot] = bool(terminal)
        self.next_slot[slot] = nxt
        self.pointed_by[nxt] = slot
        self.valid[slot] = True
        self.num_valid += 1

    def __len__(self) -> int:
        return self.num_valid

    # ------------------------------------------------------------------ reading
    def _decode(self, slots: np.ndarray) -> np.ndarray:
        c, h, w = self.obs_shape
        out = np.empty((len(slots), c, h, w), np.float32)
        bits = np.unpackbits(self.bits[slots], axis=1, count=len(self.binary) * h * w)
        out[:, list(self.binary)] = bits.reshape(len(slots), len(self.binary), h, w)
        if self.fractional:
            out[:, list(self.fractional)] = self.frac[slots] / np.float32(UINT8_MAX)
        return out

    def sample(self, batch_size: int) -> ReplayBatch:
        """Uniform sample (with replacement) of live transitions."""
        if self.num_valid == 0:
            raise RuntimeError("replay: cannot sample from an empty buffer")
        live = np.flatnonzero(self.valid)
        slots = live[self.rng.integers(0, len(live), size=batch_size)]
        nxt = self.next_slot[slots]
        return ReplayBatch(
            obs=torch.from_numpy(self._decode(slots)),
            action=torch.from_numpy(self.action[slots]),
            reward=torch.from_numpy(self.reward[slots]),
            next_obs=torch.from_numpy(self._decode(nxt)),
            goal=torch.from_numpy(self.goal[slots].astype(np.int64)),
            next_goal=torch.from_numpy(self.goal[nxt].astype(np.int64)),
            not_done=torch.from_numpy((~self.terminal[slots]).astype(np.float32)),
        )

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: getattr(self, name) for name in _SLOT_ARRAYS}
        state.update(
            obs_shape=self.obs_shape,
            fractional=self.fractional,
            cursor=self.cursor,
            writes=self.writes,
            num_valid=self.num_valid,
            pending=dict(self.pending),
            rng=self.rng.bit_generator.state,
        )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if tuple(state["obs_shape"]) != self.obs_shape or tuple(state["fractional"]) != self.fractional:
            raise ValueError(
                f"replay checkpoint layout {state['obs_shape']}/{state['fractional']} "
                f"!= {self.obs_shape}/{self.fractional}"
            )
        for name in _SLOT_ARRAYS:
            if state[name].shape != getattr(self, name).shape:
                raise ValueError(f"replay checkpoint field '{name}' has shape {state[name].shape}")
            getattr(self, name)[...] = state[name]
        self.cursor, self.writes, self.num_valid = int(state["cursor"]), int(state["writes"]), int(state["num_valid"])
        self.pending = {int(k): (int(s), int(w)) for k, (s, w) in state["pending"].items()}
        self.rng.bit_generator.state = state["rng"]
