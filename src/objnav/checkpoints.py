"""The on-disk formats of training checkpoints and policy files, read with ``weights_only=True``.

Below every stage that uses them: training writes and resumes :class:`TrainingCheckpoint`
(``last.pt``), evaluation and the learned agents read the acting weights of either file as
a :class:`PolicyFile`, and ``objnav export`` turns the one into the other. Only plain
values and tensors go in, so reading never unpickles arbitrary objects. The stored config
is the run config as a plain dict; files of older objnav versions (before the
``embodiment`` section) are read in today's layout (:func:`objnav.config.upgrade_legacy`).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from objnav.config import ConfigError, upgrade_legacy
from objnav.errors import UserError
from objnav.fileio import atomic_path

CHECKPOINT_FORMAT = "objnav-train-checkpoint"
CHECKPOINT_VERSION = 1
POLICY_FORMAT = "objnav-policy"  # acting weights only (``export_policy``): what a demo ships
KINDS = ("drq", "semexp")
# The acting networks inside each learner's state (DrqAgent's or PPO's state_dict).
ACTING_NETWORKS = {"drq": ("encoder", "actor"), "semexp": ("policy",)}
REQUIRED_KEYS = ("format", "version", "kind", "config", "in_channels", "learner", "counters", "streams")
POLICY_KEYS = ("kind", "config", "in_channels", "policy_state")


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


def _config(data: dict[str, Any], path: Path) -> dict[str, Any]:
    try:
        return upgrade_legacy(data["config"], source=str(path))
    except ConfigError as err:
        raise CheckpointError(str(err)) from err


def _kind(kind: Any, path: Path) -> str:
    if kind not in KINDS:
        raise CheckpointError(f"{path}: unknown agent kind '{kind}'")
    return str(kind)


@dataclass
class TrainingCheckpoint:
    """Everything a run needs to continue exactly (``last.pt``; see :mod:`objnav.train.checkpoint`).

    ``learner`` / ``learner_extra``: the learner's networks, optimisers and generators, and
    its counters; ``counters``, ``streams``, ``recent``: the loop's counters, every env
    stream's position and the window of recent training episodes, as plain dicts;
    ``rng``: the global generators; ``replay_file``: the replay saved beside it, if any.
    """

    kind: str
    config: dict[str, Any]
    in_channels: int
    learner: dict[str, Any]
    counters: dict[str, Any]
    streams: list[dict[str, Any]]
    houses: list[str] = field(default_factory=list)
    episode_digests: list[str] = field(default_factory=list)
    learner_extra: dict[str, Any] = field(default_factory=dict)
    recent: list[dict[str, Any]] = field(default_factory=list)
    last_eval_frames: int = -1
    rng: dict[str, Any] = field(default_factory=dict)
    replay_file: str | None = None
    # The weights the next round acts with, when the actor lags (``drq.actor_lag_rounds``):
    # {"version": int, "state": policy state}; None: the learner's current ones.
    acting: dict[str, Any] | None = None

    def to_payload(self) -> dict[str, Any]:
        """The dict ``torch.save`` writes (plain values and tensors only)."""
        return {
            "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": self.kind, "config": self.config,
            "in_channels": self.in_channels, "houses": list(self.houses), "episode_digests": list(self.episode_digests),
            "learner": self.learner, "learner_extra": self.learner_extra, "counters": self.counters,
            "streams": self.streams, "recent": self.recent, "last_eval_frames": self.last_eval_frames,
            "rng": self.rng, "replay_file": self.replay_file, "acting": self.acting,
        }

    @classmethod
    def from_payload(cls, data: dict[str, Any], path: Path) -> "TrainingCheckpoint":
        """Check a loaded file's format, version and fields (``path`` names it in errors)."""
        if data.get("format") == POLICY_FORMAT:
            raise CheckpointError(f"{path}: a policy file (acting weights only, already exported), not a training "
                                  "checkpoint; eval and demo read it as it is")
        if data.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"{path}: not an objnav training checkpoint (field 'format')")
        if data.get("version") != CHECKPOINT_VERSION:
            raise CheckpointError(f"{path}: checkpoint version {data.get('version')}, "
                                  f"this objnav reads {CHECKPOINT_VERSION}")
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise CheckpointError(f"{path}: checkpoint lacks field '{missing[0]}'")
        return cls(
            kind=str(data["kind"]), config=_config(data, path), in_channels=int(data["in_channels"]),
            learner=data["learner"], counters=data["counters"], streams=data["streams"],
            houses=list(data.get("houses", [])), episode_digests=list(data.get("episode_digests", [])),
            learner_extra=data.get("learner_extra", {}), recent=list(data.get("recent", [])),
            last_eval_frames=int(data.get("last_eval_frames", -1)), rng=data.get("rng", {}),
            replay_file=data.get("replay_file"), acting=data.get("acting"),
        )

    @property
    def frames(self) -> int:
        return int(self.counters["frames"])


def read_checkpoint(path: Path) -> TrainingCheckpoint:
    """A training checkpoint, checked for its format, version and fields."""
    return TrainingCheckpoint.from_payload(load_file(path), Path(path))


def policy_state_of(kind: str, learner_state: dict[str, Any]) -> dict[str, Any]:
    """The acting weights inside a learner's state (DrqAgent's or PPO's state_dict)."""
    return {net: learner_state[net] for net in ACTING_NETWORKS[kind]}


@dataclass
class PolicyFile:
    """What evaluation needs of either file: kind, run config, input channels, acting weights."""

    kind: str
    config: dict[str, Any]
    in_channels: int
    policy_state: dict[str, Any]
    frames: int | None = None  # the training frames behind the weights (None: a file that does not say)

    @classmethod
    def of_checkpoint(cls, ckpt: TrainingCheckpoint, path: Path) -> "PolicyFile":
        kind = _kind(ckpt.kind, path)
        try:
            state = policy_state_of(kind, ckpt.learner)
        except KeyError as err:
            raise CheckpointError(f"{path}: learner state lacks {err}") from err
        return cls(kind, ckpt.config, ckpt.in_channels, state, ckpt.frames)


def weights_digest(policy: PolicyFile) -> str:
    """SHA-256 of the acting weights (kind, input channels, every tensor's name, dtype, shape
    and bytes): the same for a ``last.pt`` and the policy file exported from it, wherever
    either lies, and different for any other weights."""
    h = hashlib.sha256(f"{policy.kind}:{policy.in_channels}".encode())

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key in sorted(value, key=str):
                walk(f"{prefix}.{key}", value[key])
        elif torch.is_tensor(value):
            t = value.detach().cpu().contiguous().reshape(-1)
            h.update(f"{prefix}:{t.dtype}:{tuple(value.shape)}".encode())
            h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        else:
            h.update(f"{prefix}={value!r}".encode())

    walk("", policy.policy_state)
    return h.hexdigest()


def read_policy(path: Path) -> PolicyFile:
    """The acting part of a policy file (``objnav export``) or of a training checkpoint."""
    path = Path(path)
    raw = load_file(path)
    if raw.get("format") == POLICY_FORMAT:
        missing = [k for k in POLICY_KEYS if k not in raw]
        if missing:
            raise CheckpointError(f"{path}: policy file lacks field '{missing[0]}'")
        source = raw.get("source")
        frames = source.get("frames") if isinstance(source, dict) else None
        return PolicyFile(_kind(raw["kind"], path), _config(raw, path), int(raw["in_channels"]), raw["policy_state"],
                          int(frames) if isinstance(frames, int) else None)
    return PolicyFile.of_checkpoint(TrainingCheckpoint.from_payload(raw, path), path)


def export_policy(checkpoint: Path, out: Path) -> dict[str, Any]:
    """Write the acting weights of a training checkpoint to ``out`` (atomically).

    A DrQ ``last.pt`` also holds both critics, their targets and three Adam states (65 MB
    at the cpu profile); the exported file holds the encoder and actor only, and records
    where it came from (checkpoint, frames, config). Evaluation reads either file.
    """
    ckpt = read_checkpoint(Path(checkpoint))
    policy = PolicyFile.of_checkpoint(ckpt, Path(checkpoint))
    doc = {"format": POLICY_FORMAT, "version": CHECKPOINT_VERSION, "kind": policy.kind, "config": policy.config,
           "in_channels": policy.in_channels, "policy_state": policy.policy_state,
           "source": {"checkpoint": str(checkpoint), "frames": ckpt.frames}}
    atomic_save(doc, Path(out))
    return doc
