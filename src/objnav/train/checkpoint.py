"""Training checkpoints: what goes into ``last.pt`` beside the learner, and the replay file.

The file format itself (:class:`~objnav.checkpoints.TrainingCheckpoint`, read with
``torch.load(weights_only=True)``) lives in :mod:`objnav.checkpoints`, below the agents
that read its acting weights.

``last.pt`` holds everything a run needs to continue exactly: the learner (networks,
optimisers, temperature, its generators), the counters (frames, decisions, episodes,
updates, rounds, next evaluation / checkpoint), every env stream's episode position, the
window of recent training episodes behind ``metrics.csv``'s train columns, the python /
numpy / torch global RNG states, the elapsed wall time and the full config. Only plain
values and tensors go in, so a checkpoint is read without unpickling arbitrary objects.

The DrQ replay buffer (optional, ``train.save_replay``) goes into its own file
``replay_<frames>.pt`` named by ``last.pt``: ``last.pt`` stays small for evaluation, and
the pair is consistent after a crash at any moment (the new replay file is written
first, then ``last.pt`` is replaced, then older replay files are deleted). Slots the
buffer never wrote are not saved (a buffer far from capacity saves only what it holds).
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from objnav.checkpoints import CHECKPOINT_FORMAT, CheckpointError, atomic_save, load_file

LAST_CHECKPOINT = "last.pt"
REPLAY_PREFIX = "replay_"
REPLAY_SUFFIX = ".pt"
REPLAY_FORMAT = CHECKPOINT_FORMAT + "-replay"


# ---------------------------------------------------------------- global RNGs
def rng_states() -> dict[str, Any]:
    """python, numpy (legacy global) and torch global generator states, as plain values."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {"python": random.getstate(), "numpy": [kind, keys.tolist(), int(pos), int(has_gauss), float(cached)],
            "torch": torch.get_rng_state()}


def restore_rng_states(state: dict[str, Any]) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    kind, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(state["torch"])


# ---------------------------------------------------------------- replay buffer
def replay_path(run_dir: Path, frames: int) -> Path:
    return Path(run_dir) / f"{REPLAY_PREFIX}{frames:012d}{REPLAY_SUFFIX}"


def replay_state(replay: Any) -> dict[str, Any]:
    """The buffer's state with arrays as tensors, cut to the slots it ever wrote."""
    state = replay.state_dict()
    used = min(int(state["writes"]), replay.num_slots)
    out: dict[str, Any] = {"used_slots": used, "num_slots": replay.num_slots}
    for key, value in state.items():
        out[key] = torch.from_numpy(np.ascontiguousarray(value[:used])) if isinstance(value, np.ndarray) else value
    return out


def load_replay_state(replay: Any, state: dict[str, Any], source: Path) -> None:
    """Fill a *fresh* buffer (never written) from :func:`replay_state`'s output."""
    if replay.writes != 0:
        raise RuntimeError("load_replay_state needs a fresh replay buffer")
    if int(state["num_slots"]) != replay.num_slots:
        raise CheckpointError(f"{source}: replay has {state['num_slots']} slots, the config gives {replay.num_slots}")
    used = int(state["used_slots"])
    full = replay.state_dict()  # the fresh buffer's arrays hold the values of never-written slots
    for key, value in state.items():
        if key in ("used_slots", "num_slots"):
            continue
        if isinstance(value, torch.Tensor):
            array = full[key].copy()
            array[:used] = value.numpy()
            full[key] = array
        else:
            full[key] = value
    replay.load_state_dict(full)


def save_replay(replay: Any, run_dir: Path, frames: int) -> Path:
    path = replay_path(run_dir, frames)
    atomic_save({"format": REPLAY_FORMAT, "frames": frames, "replay": replay_state(replay)}, path)
    return path


def load_replay(replay: Any, path: Path, frames: int) -> None:
    data = load_file(path)
    if data.get("frames") != frames:
        raise CheckpointError(f"{path}: replay saved at {data.get('frames')} frames, checkpoint is at {frames}")
    load_replay_state(replay, data["replay"], path)


def remove_stale_replays(run_dir: Path, keep: Path | None) -> None:
    """Delete replay files other than ``keep`` (after ``last.pt`` points at ``keep``)."""
    for path in Path(run_dir).glob(f"{REPLAY_PREFIX}*{REPLAY_SUFFIX}"):
        if keep is None or path.name != keep.name:
            path.unlink(missing_ok=True)
