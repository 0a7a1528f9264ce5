"""What an evaluation of a segmenter found, as typed values (``objnav perception report``).

:func:`objnav.perception.evaluation.evaluate` gives a :class:`SegmenterMetrics`, the
report adds where it came from (:class:`ReportMetrics`) and writes ``metrics.json`` from
``as_dict``: the layout (keys in this order) the report has always written.
:func:`read_metrics` reads such a file back, also one written before these types
(an absent ``depth_noise`` or ``fp_sources`` reads as none); a malformed field is a
:class:`MetricsFileError` naming the file and the field.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from objnav.errors import UserError
from objnav.stored import FieldCheck, is_integer, is_number
from objnav.task.robot_config import DepthNoiseConfig
from objnav.sim.categories import CATEGORIES

DROPOUT_SIDES = 4  # DepthNoiseConfig.dropout_border: top, bottom, left, right


class MetricsFileError(UserError, ValueError):
    """A stored ``metrics.json`` that is not JSON or has a malformed field."""


def _most_first(sources: Mapping[str, float]) -> dict[str, float]:
    """False-blob sources largest share first, as the evaluation lists them (``metrics.json``
    is written with sorted keys, so a file read back lists them by name)."""
    rank = {name: i for i, name in enumerate(CATEGORIES)}
    return dict(sorted(sources.items(), key=lambda kv: (-kv[1], rank.get(kv[0], len(rank)), kv[0])))


@dataclass(frozen=True)
class CategoryMetrics:
    """One goal category's figures over all frames (see :mod:`objnav.perception.evaluation`)."""

    iou: float
    precision: float
    recall: float
    recall_by_distance: tuple[float | None, ...]  # per distance bin; None for a bin without object views
    views_by_distance: tuple[int, ...]
    near_recall: float  # NaN when no object was seen near
    near_views: int
    fp_frame_share: float
    fp_sources: Mapping[str, float]  # true category -> share of the false-blob pixels on it (the top few)
    passes: bool  # the quality floor

    def as_dict(self) -> dict[str, Any]:
        return {
            "iou": self.iou, "precision": self.precision, "recall": self.recall,
            "recall_by_distance": list(self.recall_by_distance),
            "views_by_distance": list(self.views_by_distance),
            "near_recall": self.near_recall, "near_views": self.near_views,
            "fp_frame_share": self.fp_frame_share,
            "fp_sources": dict(self.fp_sources),
            "passes": self.passes,
        }

    @classmethod
    def from_dict(cls, data: Any, check: FieldCheck) -> "CategoryMetrics":
        data = check.mapping(data)
        recall = check.get(data, "recall_by_distance",
                           lambda v: isinstance(v, list) and all(r is None or is_number(r) for r in v),
                           "a list of numbers or nulls")
        views = check.get(data, "views_by_distance", lambda v: isinstance(v, list) and all(map(is_integer, v)),
                          "a list of integers")
        sources = check.get(data, "fp_sources", lambda v: isinstance(v, dict) and all(map(is_number, v.values())),
                            "a mapping of category to share", {})
        return cls(
            iou=check.number(data, "iou"), precision=check.number(data, "precision"),
            recall=check.number(data, "recall"),
            recall_by_distance=tuple(recall), views_by_distance=tuple(views),
            near_recall=check.number(data, "near_recall"), near_views=check.integer(data, "near_views"),
            fp_frame_share=check.number(data, "fp_frame_share"),
            fp_sources=_most_first(sources), passes=check.flag(data, "passes"),
        )


@dataclass(frozen=True)
class SegmenterMetrics:
    """A segmenter's figures on a set of frames, per goal category and pooled."""

    pooled_iou: float  # all goal pixels counted together
    frames: int
    min_score: float  # a pixel counts as a category from this score up
    categories: Mapping[str, CategoryMetrics]  # goal category -> its figures, in GOAL_CATEGORIES order
    mean_iou: float  # mean of the per-category IoUs
    all_pass: bool

    def as_dict(self) -> dict[str, Any]:
        return {
            "pooled_iou": self.pooled_iou,
            "frames": self.frames,
            "min_score": self.min_score,
            "categories": {name: c.as_dict() for name, c in self.categories.items()},
            "mean_iou": self.mean_iou,
            "all_pass": self.all_pass,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], check: FieldCheck) -> "SegmenterMetrics":
        cats = check.at("categories")
        return cls(
            pooled_iou=check.number(data, "pooled_iou"), frames=check.integer(data, "frames"),
            min_score=check.number(data, "min_score"),
            categories={str(k): CategoryMetrics.from_dict(v, cats.at(str(k)))
                        for k, v in cats.mapping(data.get("categories")).items()},
            mean_iou=check.number(data, "mean_iou"), all_pass=check.flag(data, "all_pass"),
        )


@dataclass(frozen=True)
class FrameTiming:
    """Median milliseconds per single-frame ``predict`` call: wall clock and this thread's CPU time."""

    wall_ms: float
    cpu_ms: float

    def as_dict(self) -> dict[str, float]:
        return {"wall_ms": self.wall_ms, "cpu_ms": self.cpu_ms}

    @classmethod
    def from_dict(cls, data: Any, check: FieldCheck) -> "FrameTiming":
        data = check.mapping(data)
        return cls(wall_ms=check.number(data, "wall_ms"), cpu_ms=check.number(data, "cpu_ms"))


def _depth_noise(data: Any, check: FieldCheck) -> DepthNoiseConfig:
    """A stored ``asdict(DepthNoiseConfig)``; a field it lacks (an older file) keeps its default."""
    data = check.mapping(data)
    values: dict[str, Any] = {}
    for f in fields(DepthNoiseConfig):
        if f.name not in data:
            continue
        if f.name == "enabled":
            values[f.name] = check.flag(data, f.name)
        elif f.name == "dropout_border":
            border = check.get(data, f.name, lambda v: isinstance(v, list) and len(v) == DROPOUT_SIDES
                               and all(map(is_number, v)), f"a list of {DROPOUT_SIDES} numbers")
            values[f.name] = tuple(border)
        else:
            values[f.name] = check.number(data, f.name)
    return DepthNoiseConfig(**values)


@dataclass(frozen=True)
class ReportMetrics:
    """Everything ``metrics.json`` holds: the evaluation, and the weights, data and machine behind it."""

    evaluation: SegmenterMetrics
    weights: str
    dataset: str  # dataset tag of the val renders
    val_houses: int
    train_houses: int
    train_frames: int | None  # None: the weights' record does not say
    epochs: int
    resolution: str  # "<width>x<height>"
    ms_per_frame: FrameTiming
    trained_on: str | None  # dataset tag of the training renders, as the weights' record says
    host: str
    commit: str
    seed: int
    in_depth: bool  # whether the network takes depth
    depth_noise: DepthNoiseConfig | None  # the robot's depth sensor the segmenter saw; None: true depth

    def as_dict(self) -> dict[str, Any]:
        return {
            **self.evaluation.as_dict(),
            "weights": self.weights, "dataset": self.dataset, "val_houses": self.val_houses,
            "train_houses": self.train_houses, "train_frames": self.train_frames, "epochs": self.epochs,
            "resolution": self.resolution, "ms_per_frame": self.ms_per_frame.as_dict(), "trained_on": self.trained_on,
            "host": self.host, "commit": self.commit, "seed": self.seed, "in_depth": self.in_depth,
            "depth_noise": None if self.depth_noise is None else asdict(self.depth_noise),
        }

    @classmethod
    def from_dict(cls, data: Any, file: Path | str) -> "ReportMetrics":
        """The metrics of a stored ``metrics.json`` (``file`` names it in errors)."""
        check = FieldCheck(file, MetricsFileError)
        if not isinstance(data, Mapping):
            raise MetricsFileError(f"{file}: must hold a JSON object, got a {type(data).__name__}", file=file)
        return cls(
            evaluation=SegmenterMetrics.from_dict(data, check),
            weights=check.text(data, "weights"), dataset=check.text(data, "dataset"),
            val_houses=check.integer(data, "val_houses"), train_houses=check.integer(data, "train_houses"),
            train_frames=check.optional(data, "train_frames", check.integer), epochs=check.integer(data, "epochs"),
            resolution=check.text(data, "resolution"),
            ms_per_frame=FrameTiming.from_dict(data.get("ms_per_frame"), check.at("ms_per_frame")),
            trained_on=check.optional(data, "trained_on", check.text), host=check.text(data, "host"),
            commit=check.text(data, "commit"), seed=check.integer(data, "seed"), in_depth=check.flag(data, "in_depth"),
            depth_noise=None if data.get("depth_noise") is None
            else _depth_noise(data["depth_noise"], check.at("depth_noise")),
        )


def read_metrics(path: Path | str) -> ReportMetrics:
    """A report's ``metrics.json``; :class:`MetricsFileError` naming the file (and field) otherwise."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MetricsFileError(f"{path}: metrics file not found (write one with 'objnav perception report')",
                               file=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MetricsFileError(f"{path}: not a readable metrics JSON file ({err})", file=path) from None
    return ReportMetrics.from_dict(data, path)
