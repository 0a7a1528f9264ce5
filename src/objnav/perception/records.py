"""A segmenter weights file's training record, as typed values.

``objnav perception train`` writes the record (:class:`TrainingRecord`, its val-loss curve
as :class:`EpochRow` s) into the weights file from ``as_dict``: the layout, keys in this
order, that training has always saved. The report reads it back with ``from_dict``; a
user's weights may hold any part of it (an absent field reads as None) and fields of their
own (kept in ``extra``). A malformed field is an error naming the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from objnav.stored import FieldCheck, is_number

HISTORY_KEYS = ("epoch", "train_loss", "val_loss", "val_goal_miou")  # what a report plots of each epoch


@dataclass(frozen=True)
class EpochRow:
    """One epoch of training: a row of the curve (``<out stem>.curve.csv``)."""

    epoch: int
    train_loss: float  # on the augmented train crops
    val_loss: float
    val_goal_miou: float  # mean IoU of the goal classes on the val renders (argmax)
    seconds: float | None = None  # the epoch's running time; None in a record that does not say

    def as_dict(self) -> dict[str, float]:
        row = {"epoch": self.epoch, "train_loss": self.train_loss, "val_loss": self.val_loss,
               "val_goal_miou": self.val_goal_miou}
        return row if self.seconds is None else {**row, "seconds": self.seconds}

    @classmethod
    def from_dict(cls, row: Any, check: FieldCheck, name: str) -> "EpochRow":
        """Row ``name`` (a full field path, e.g. ``record.history[3]``) of a stored history."""
        seconds = row.get("seconds") if isinstance(row, dict) else None
        if (not isinstance(row, dict) or not all(is_number(row.get(k)) for k in HISTORY_KEYS)
                or not (seconds is None or is_number(seconds))):
            raise check.fail(name, f"a mapping of numbers {', '.join(HISTORY_KEYS)}", row)
        return cls(row["epoch"], row["train_loss"], row["val_loss"], row["val_goal_miou"], seconds)


def _strings(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _numbers(value: Any) -> bool:
    return isinstance(value, list) and all(map(is_number, value))


@dataclass(frozen=True)
class TrainingRecord:
    """How a segmenter was trained; None: the record does not say (a user's own weights)."""

    profile: str | None = None
    dataset: str | None = None  # dataset tag of the training renders
    resolution: str | None = None  # "<width>x<height>"
    sim: Mapping[str, Any] | None = None  # the renders' SimConfig, as stored (provenance only)
    embodiment: Mapping[str, Any] | None = None  # the renders' Embodiment, as stored (provenance only)
    commit: str | None = None
    command: str | None = None
    train: Mapping[str, Any] | None = None  # the training settings that a resume must match, as stored
    seed: int | None = None
    houses: tuple[str, ...] | None = None  # the train houses
    frames: int | None = None  # train renders
    history: tuple[EpochRow, ...] | None = None  # one row per epoch
    class_weights: tuple[float, ...] | None = None  # of the cross-entropy, background first
    device: str | None = None  # where it trained (records before the device setting lack it)
    extra: Mapping[str, Any] = field(default_factory=dict)  # fields of a user's own, as stored

    def as_dict(self) -> dict[str, Any]:
        """The stored record: the fields it holds, in this order, then ``extra``."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "extra" or value is None:
                continue
            if f.name == "history":
                value = [row.as_dict() for row in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return {**out, **self.extra}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], check: FieldCheck) -> "TrainingRecord":
        """A stored record (``check`` names its file, with the prefix ``record``)."""
        houses = check.get(data, "houses", _strings, "a list of strings", None)
        history = check.get(data, "history", lambda v: isinstance(v, list), "a list", None)
        weights = check.optional(data, "class_weights",
                                 lambda d, k: check.get(d, k, _numbers, "a list of numbers"))
        mapping = lambda d, k: check.get(d, k, lambda v: isinstance(v, dict), "a mapping")  # noqa: E731
        typed = {f.name for f in fields(cls)} - {"extra"}
        return cls(
            profile=check.optional(data, "profile", check.text), dataset=check.optional(data, "dataset", check.text),
            resolution=check.optional(data, "resolution", check.text), sim=check.optional(data, "sim", mapping),
            embodiment=check.optional(data, "embodiment", mapping), commit=check.optional(data, "commit", check.text),
            command=check.optional(data, "command", check.text), train=check.optional(data, "train", mapping),
            seed=check.optional(data, "seed", check.integer),
            houses=None if houses is None else tuple(houses),
            frames=check.optional(data, "frames", check.integer),
            history=None if history is None else tuple(
                EpochRow.from_dict(row, check, check.name(f"history[{i}]")) for i, row in enumerate(history)),
            class_weights=None if weights is None else tuple(weights),
            device=check.optional(data, "device", check.text),
            extra={k: v for k, v in data.items() if k not in typed},
        )
