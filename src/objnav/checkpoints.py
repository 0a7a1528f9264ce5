"""The on-disk formats of training checkpoints and policy files, read with ``weights_only=True``.

Below every stage that uses them: training writes and resumes :class:`TrainingCheckpoint`
(``last.pt``), evaluation and the learned agents read the acting weights of either file as
a :class:`PolicyFile`, and ``objnav export`` turns the one into the other. Only plain
values and tensors go in, so reading never unpickles arbitrary objects. The stored config
is the run config as a plain dict; files of older objnav versions (before the
``embodiment`` section) are read in today's layout (:func:`objnav.config.upgrade_legacy`).
Every field read is checked for its type (a :class:`CheckpointError` naming the file and the
field), and ``export`` never writes over a training checkpoint.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from objnav.config import ConfigError, upgrade_legacy
from objnav.errors import UserError
from objnav.fileio import atomic_path
from objnav.stored import is_integer, is_number, shown

CHECKPOINT_FORMAT = "objnav-train-checkpoint"
CHECKPOINT_VERSION = 1
POLICY_FORMAT = "objnav-policy"  # acting weights only (``export_policy``): what a demo ships
KINDS = ("drq", "semexp")
# The acting networks inside each learner's state (DrqAgent's or PPO's state_dict).
ACTING_NETWORKS = {"drq": ("encoder", "actor"), "semexp": ("policy",)}
REQUIRED_KEYS = ("format", "version", "kind", "config", "in_channels", "learner", "counters", "streams")
POLICY_KEYS = ("kind", "config", "in_channels", "policy_state")
# The loop's counters (:class:`objnav.train.loop.Counters`) as ``last.pt`` stores them, with
# their types. Every checkpoint has those of the first format; LATER_COUNTERS were added
# since and read as 0.0 from the files of before (a run never stopped, no collect time).
COUNTER_TYPES: dict[str, type] = {
    "frames": int, "decisions": int, "episodes": int, "rounds": int, "wall_s": float, "paused_s": float,
    "train_s": float, "collect_s": float, "next_eval": int, "next_checkpoint": int,
}
LATER_COUNTERS = ("paused_s", "collect_s")
# One env stream's position (:meth:`objnav.train.episodes.StreamState.as_dict`).
STREAM_TYPES: dict[str, type] = {"stream": int, "num_episodes": int, "run_seed": int, "order": list, "cursor": int,
                                 "draws": int, "rng": dict}
# The learner's own counters (:meth:`objnav.train.learner.LearnerCounters.extra_state`).
LEARNER_EXTRA_TYPES: dict[str, type] = {"version": int, "updates": int, "update_seconds": float}
TYPE_WORDS = {int: "an integer", float: "a number", str: "a string", list: "a list", dict: "a mapping"}


class CheckpointError(UserError, ValueError):
    """A checkpoint that is missing, unreadable or of another kind; names the file."""


def atomic_save(obj: Any, path: Path) -> None:
    """``torch.save`` through a temporary file in the same folder, then ``os.replace``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())


def check_checkpoint_path(path: Path | str) -> Path:
    """``path`` if it is a file; a :class:`CheckpointError` for a folder or nothing there."""
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(f"{path}: a folder, not a checkpoint file", file=path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}", file=path)
    return path


def load_file(path: Path) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` with errors that name the file."""
    path = check_checkpoint_path(path)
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


# ---------------------------------------------------------------- checking fields
def field_error(path: Path, field: str, problem: str) -> CheckpointError:
    """``<path>: field '<field>' <problem>``, with the file and field on the error."""
    return CheckpointError(f"{path}: field '{field}' {problem}", file=path, field=field)


def _checked(value: Any, kind: type, path: Path, field: str, minimum: float | None = None) -> Any:
    """``value`` if it is of ``kind`` (int: not a bool; float: any finite real number) and not
    below ``minimum``; else a :func:`field_error`."""
    if kind is int:
        ok = is_integer(value)
    elif kind is float:
        ok = is_number(value) and math.isfinite(value)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise field_error(path, field, f"is {shown(value)}, not {TYPE_WORDS.get(kind, kind.__name__)}")
    if minimum is not None and value < minimum:
        raise field_error(path, field, f"is {value}, below {minimum}")
    return value


def _config(data: dict[str, Any], path: Path) -> dict[str, Any]:
    _checked(data["config"], dict, path, "config")
    try:
        return upgrade_legacy(data["config"], source=str(path))
    except ConfigError as err:
        raise CheckpointError(str(err), file=path, field="config") from err


def _kind(kind: Any, path: Path) -> str:
    if kind not in KINDS:
        raise CheckpointError(f"{path}: unknown agent kind {shown(kind)} (field 'kind'; known: {', '.join(KINDS)})",
                              file=path, field="kind")
    return str(kind)


def _channels(value: Any, path: Path) -> int:
    return int(_checked(value, int, path, "in_channels", minimum=1))


def _networks(value: Any, kind: str, path: Path, field: str) -> dict[str, Any]:
    """A state holding each acting network of ``kind`` as a mapping of tensor names to tensors."""
    _checked(value, dict, path, field)
    for net in ACTING_NETWORKS[kind]:
        if net not in value:
            raise field_error(path, f"{field}.{net}", f"is missing (a {kind} state holds "
                              f"{', '.join(ACTING_NETWORKS[kind])})")
        _checked(value[net], dict, path, f"{field}.{net}")
        for name, tensor in value[net].items():
            if not torch.is_tensor(tensor):
                raise field_error(path, f"{field}.{net}.{name}", f"is {shown(tensor)}, not a tensor")
    return value


def _record(value: Any, types: dict[str, type], path: Path, field: str, minimum: dict[str, float] | None = None,
            later: tuple[str, ...] = ()) -> dict[str, Any]:
    """A mapping with each key of ``types`` of its type (``later`` ones may be missing)."""
    _checked(value, dict, path, field)
    for key, kind in types.items():
        if key in value:
            _checked(value[key], kind, path, f"{field}.{key}", minimum=(minimum or {}).get(key))
        elif key not in later:
            raise field_error(path, f"{field}.{key}", "is missing")
    return value


def _counters(value: Any, path: Path) -> dict[str, Any]:
    _record(value, COUNTER_TYPES, path, "counters", dict.fromkeys(COUNTER_TYPES, 0), LATER_COUNTERS)
    unknown = sorted(set(value) - set(COUNTER_TYPES), key=str)
    if unknown:
        raise field_error(path, f"counters.{unknown[0]}", "is not a counter this objnav knows (known: "
                          f"{', '.join(COUNTER_TYPES)})")
    return {key: value.get(key, 0.0) for key in COUNTER_TYPES}  # LATER_COUNTERS: 0.0 in files of before


def _streams(value: Any, path: Path) -> list[dict[str, Any]]:
    _checked(value, list, path, "streams")
    if not value:
        raise field_error(path, "streams", "is empty (a run has one env stream or more)")
    floors = {key: 0 for key, kind in STREAM_TYPES.items() if kind is int and key != "run_seed"}
    for i, stream in enumerate(value):
        _record(stream, STREAM_TYPES, path, f"streams[{i}]", floors)
        for j, index in enumerate(stream["order"]):
            _checked(index, int, path, f"streams[{i}].order[{j}]", minimum=0)
    return list(value)


def _list_of(value: Any, kind: type, path: Path, field: str) -> list[Any]:
    _checked(value, list, path, field)
    for i, item in enumerate(value):
        _checked(item, kind, path, f"{field}[{i}]")
    return list(value)


def _acting(value: Any, kind: str, path: Path) -> dict[str, Any] | None:
    if value is None:
        return None
    # "decisions": saved since the next round's random-goal share needed it
    _record(value, {"version": int, "state": dict, "decisions": int}, path, "acting",
            {"version": 0, "decisions": 0}, later=("decisions",))
    _networks(value["state"], kind, path, "acting.state")
    return value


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
            raise CheckpointError(f"{path}: checkpoint lacks field '{missing[0]}'", file=path, field=missing[0])
        kind = _kind(data["kind"], path)
        replay_file = data.get("replay_file")
        if replay_file is not None:
            _checked(replay_file, str, path, "replay_file")
        return cls(
            kind=kind, config=_config(data, path), in_channels=_channels(data["in_channels"], path),
            learner=_networks(data["learner"], kind, path, "learner"), counters=_counters(data["counters"], path),
            streams=_streams(data["streams"], path), houses=_list_of(data.get("houses", []), str, path, "houses"),
            episode_digests=_list_of(data.get("episode_digests", []), str, path, "episode_digests"),
            learner_extra=_record(data.get("learner_extra", {}), LEARNER_EXTRA_TYPES, path, "learner_extra",
                                  dict.fromkeys(LEARNER_EXTRA_TYPES, 0)),
            recent=_list_of(data.get("recent", []), dict, path, "recent"),
            last_eval_frames=int(_checked(data.get("last_eval_frames", -1), int, path, "last_eval_frames", minimum=-1)),
            rng=_checked(data.get("rng", {}), dict, path, "rng"), replay_file=replay_file,
            acting=_acting(data.get("acting"), kind, path),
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
        kind = _kind(raw["kind"], path)
        return PolicyFile(kind, _config(raw, path), _channels(raw["in_channels"], path),
                          _networks(raw["policy_state"], kind, path, "policy_state"),
                          int(frames) if isinstance(frames, int) else None)
    return PolicyFile.of_checkpoint(TrainingCheckpoint.from_payload(raw, path), path)


def export_policy(checkpoint: Path, out: Path) -> dict[str, Any]:
    """Write the acting weights of a training checkpoint to ``out`` (atomically).

    A DrQ ``last.pt`` also holds both critics, their targets and three Adam states (65 MB
    at the cpu profile); the exported file holds the encoder and actor only, and records
    where it came from (checkpoint, frames, config). Evaluation reads either file.
    """
    checkpoint, out = Path(checkpoint), Path(out)
    ckpt = read_checkpoint(checkpoint)
    policy = PolicyFile.of_checkpoint(ckpt, checkpoint)
    _check_export_target(checkpoint, out)
    doc = {"format": POLICY_FORMAT, "version": CHECKPOINT_VERSION, "kind": policy.kind, "config": policy.config,
           "in_channels": policy.in_channels, "policy_state": policy.policy_state,
           "source": {"checkpoint": str(checkpoint), "frames": ckpt.frames}}
    atomic_save(doc, out)
    return doc


def _check_export_target(checkpoint: Path, out: Path) -> None:
    """Refuse an ``out`` that is the checkpoint read (by any name: a link, a relative path) or
    another training checkpoint: the policy file would replace the state a run resumes from."""
    if out.exists() and os.path.samefile(checkpoint, out):
        raise CheckpointError(f"{out}: is the checkpoint read (--checkpoint {checkpoint}); the policy file would "
                              "replace the training state it resumes from: choose another --out",
                              file=out, field="--out")
    if out.is_file():
        try:
            existing = load_file(out)
        except CheckpointError:
            return  # not an objnav file: nothing a run needs
        if existing.get("format") == CHECKPOINT_FORMAT:
            raise CheckpointError(f"{out}: holds a training checkpoint, which the policy file would replace (a run "
                                  "resumes from it): choose another --out, or remove it first", file=out, field="--out")
