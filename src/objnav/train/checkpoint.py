"""Training checkpoints: atomic files, loadable with ``torch.load(weights_only=True)``.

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

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from objnav.errors import UserError
from objnav.fileio import atomic_path

CHECKPOINT_FORMAT = "objnav-train-checkpoint"
CHECKPOINT_VERSION = 1
LAST_CHECKPOINT = "last.pt"
REPLAY_PREFIX = "replay_"
REPLAY_SUFFIX = ".pt"
REQUIRED_KEYS = ("format", "version", "kind", "config", "in_channels", "learner", "counters", "streams")


class CheckpointError(UserError, ValueError):
    """A checkpoint that is missing, unreadable or of another kind; names the file."""


def atomic_save(obj: Any, path: Path) -> None:
    """``torch.save`` through a temporary file in the same folder, then ``os.replace``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())


def load_file(path: Path) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}", file=path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is the same error to the user
        # torch's own text is left out: it is many lines and may advise loading with
        # weights_only=False, i.e. running whatever code the file holds.
        raise CheckpointError(f"{path}: not a readable objnav checkpoint ({type(err).__name__}: truncated, "
                              "damaged, or not written by objnav)", file=path) from err
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: not a training checkpoint (top level is {type(data).__name__})")
    return data


def read_checkpoint(path: Path) -> dict[str, Any]:
    """A training checkpoint, checked for its format, version and fields."""
    return _checked(load_file(path), path)


def _checked(data: dict[str, Any], path: Path) -> dict[str, Any]:
    if data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not an objnav training checkpoint (field 'format')")
    if data.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: checkpoint version {data.get('version')}, "
                              f"this objnav reads {CHECKPOINT_VERSION}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks field '{missing[0]}'")
    return data


POLICY_FORMAT = "objnav-policy"  # acting weights only (``export_policy``): what a demo ships
POLICY_KEYS = ("kind", "config", "in_channels", "policy_state")


def export_policy(checkpoint: Path, out: Path) -> dict[str, Any]:
    """Write the acting weights of a training checkpoint to ``out`` (atomically).

    A DrQ ``last.pt`` also holds both critics, their targets and three Adam states (65 MB
    at the cpu profile); the exported file holds the encoder and actor only, and records
    where it came from (checkpoint, frames, config). Evaluation reads either file.
    """
    data = read_checkpoint(Path(checkpoint))
    doc = {"format": POLICY_FORMAT, "version": CHECKPOINT_VERSION, **_policy_of(data, Path(checkpoint)),
           "source": {"checkpoint": str(checkpoint), "frames": int(data["counters"]["frames"])}}
    atomic_save(doc, Path(out))
    return doc


def read_policy(path: Path) -> dict[str, Any]:
    """What evaluation needs of a checkpoint: kind, config, input channels, acting weights."""
    from objnav.agents.learned import KINDS

    raw = load_file(path)
    if raw.get("format") == POLICY_FORMAT:
        missing = [k for k in POLICY_KEYS if k not in raw]
        if missing:
            raise CheckpointError(f"{path}: policy file lacks field '{missing[0]}'")
        if raw["kind"] not in KINDS:
            raise CheckpointError(f"{path}: unknown agent kind '{raw['kind']}'")
        return {k: raw[k] for k in POLICY_KEYS}
    return _policy_of(_checked(raw, path), path)


def _policy_of(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The acting part of a loaded training checkpoint (``path`` names it in errors)."""
    from objnav.agents.learned import KINDS, policy_state_of

    if data["kind"] not in KINDS:
        raise CheckpointError(f"{path}: unknown agent kind '{data['kind']}'")
    try:
        state = policy_state_of(data["kind"], data["learner"])
    except KeyError as err:
        raise CheckpointError(f"{path}: learner state lacks {err}") from err
    return {"kind": data["kind"], "config": data["config"], "in_channels": data["in_channels"],
            "policy_state": state}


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
    atomic_save({"format": CHECKPOINT_FORMAT + "-replay", "frames": frames, "replay": replay_state(replay)}, path)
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
