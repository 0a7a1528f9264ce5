"""Typed ``summary.json``: a stored statistic, a group's statistics, an evaluation's summary.

An evaluation's summary crosses stages (the harness writes it; training's periodic
evaluation, ``objnav eval``, ``objnav compare``, the experiment tables and ``objnav relabel``
read it), so its values are typed fields, not string keys in a dict. ``as_dict()`` is the
file's layout exactly, key order included, so a summary read and written back keeps its
bytes; ``from_dict`` checks every field it types (through :class:`objnav.stored.FieldCheck`,
as every stored file is read) and names the file and field that is wrong.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from objnav.eval.plan import EvalError
from objnav.stored import FieldCheck, is_integer, is_number
from objnav.task.metrics import MetricSummary

# Metrics summarised overall (mean and 95% CI), and those of the per-category/house tables.
SUMMARY_METRICS = ("success", "spl", "softspl", "dts", "path_length", "collisions", "steps")
TABLE_METRICS = ("success", "spl", "softspl", "dts")
SUMMARY_FILE = "summary.json"
# What ran an evaluation, where, in summary.json's order (profile alone comes before the
# numbers). Written null when unknown, but for WHEN_SET's; a file that lacks one (hand-made,
# or from an early objnav) keeps lacking it when written back (EvalSummary.missing).
PROVENANCE_FIELDS = ("profile", "seed", "episodes_per_scene", "checkpoint", "plan_digest", "workers", "backend",
                     "scenes", "success_region", "command", "git_commit", "git_dirty", "machine", "seconds")
# Written only when set: summaries from before the Ray backend have no backend, built-in
# dataset runs no scenes/success_region, runs never relabelled no relabelled.
WHEN_SET = frozenset({"backend", "scenes", "success_region"})
STAT_SHAPE = '{"mean": number, "ci95": [low, high]} (numbers, or null bounds)'


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class MetricStat:
    """The mean of one metric and its 95% interval, as summary.json stores it (``ci95``).

    Not :class:`~objnav.task.metrics.MetricSummary`: the file keeps neither the episode
    count nor the standard deviation, and a missing bound (under 2 episodes) is None
    (``null``), not NaN. Values are kept as read, so a file written back keeps its bytes.
    """

    mean: float
    ci_low: float | None = None
    ci_high: float | None = None

    @classmethod
    def of(cls, summary: MetricSummary) -> MetricStat:
        """The stored form of a computed summary (NaN bounds become None)."""
        return cls(summary.mean, _finite_or_none(summary.ci_low), _finite_or_none(summary.ci_high))

    @property
    def has_interval(self) -> bool:
        return self.ci_low is not None and self.ci_high is not None

    def as_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "ci95": [self.ci_low, self.ci_high]}

    @classmethod
    def from_dict(cls, doc: Any, check: FieldCheck) -> MetricStat:
        """``check``: the file and this statistic's field (``spl``, ``per_house["val/h.glb"].spl``)."""
        ci = doc.get("ci95") if isinstance(doc, Mapping) else None
        if (not isinstance(doc, Mapping) or not is_number(doc.get("mean")) or not isinstance(ci, list)
                or len(ci) != 2 or not all(b is None or is_number(b) for b in ci)):
            raise check.wrong(STAT_SHAPE, doc)
        return cls(doc["mean"], ci[0], ci[1])


def _count(doc: Mapping[str, Any], key: str, check: FieldCheck) -> int:
    return check.get(doc, key, lambda v: is_integer(v) and v >= 0, "a count of episodes")


def _stats(doc: Mapping[str, Any], names: tuple[str, ...], check: FieldCheck) -> dict[str, MetricStat]:
    return {m: MetricStat.from_dict(doc[m], check.at(m)) for m in names}


@dataclass(frozen=True)
class GroupStats:
    """One goal category's or house's episodes and the per-group table's metrics."""

    episodes: int
    success: MetricStat
    spl: MetricStat
    softspl: MetricStat
    dts: MetricStat

    def stat(self, name: str) -> MetricStat:
        if name not in TABLE_METRICS:
            raise KeyError(f"no group metric '{name}' (known: {', '.join(TABLE_METRICS)})")
        return getattr(self, name)

    def as_dict(self) -> dict[str, Any]:
        return {"episodes": self.episodes, **{m: self.stat(m).as_dict() for m in TABLE_METRICS}}

    @classmethod
    def from_dict(cls, doc: Any, check: FieldCheck) -> GroupStats:
        doc = check.mapping(doc, f"an object of episodes and {', '.join(TABLE_METRICS)}")
        missing = [k for k in ("episodes", *TABLE_METRICS) if k not in doc]
        if missing:
            raise check.lacking(missing[0])
        return cls(_count(doc, "episodes", check), **_stats(doc, TABLE_METRICS, check))


def _groups(doc: Any, check: FieldCheck) -> dict[str, GroupStats]:
    """A per-category or per-house table; a group's name (a house path, any text) is quoted in
    the field's path: ``per_house["val/h.glb"].spl``."""
    groups = check.mapping(doc, "an object of groups")
    return {name: GroupStats.from_dict(g, check.at(f'["{name}"]')) for name, g in groups.items()}


@dataclass(frozen=True)
class EvalStats:
    """The numbers of a summary, every one recomputed from the episode log.

    ``outcomes``: the failure split (share of each :class:`~objnav.task.metrics.Outcome`);
    None for logs from before it was recorded."""

    episodes: int
    success: MetricStat
    spl: MetricStat
    softspl: MetricStat
    dts: MetricStat
    path_length: MetricStat
    collisions: MetricStat
    steps: MetricStat
    per_category: Mapping[str, GroupStats]
    per_house: Mapping[str, GroupStats]
    episode_seconds: float
    outcomes: Mapping[str, float] | None = None

    def stat(self, name: str) -> MetricStat:
        """A metric by name (tables loop over metric names)."""
        if name not in SUMMARY_METRICS:
            raise KeyError(f"no summary metric '{name}' (known: {', '.join(SUMMARY_METRICS)})")
        return getattr(self, name)

    @property
    def stats(self) -> EvalStats:
        """These numbers alone (a summary's, without who ran them where)."""
        return EvalStats(**{f.name: getattr(self, f.name) for f in dataclasses.fields(EvalStats)})

    def stats_dict(self) -> dict[str, Any]:
        """The numbers' part of summary.json, in its order."""
        out: dict[str, Any] = {"episodes": self.episodes, **{m: self.stat(m).as_dict() for m in SUMMARY_METRICS},
                               "per_category": {k: g.as_dict() for k, g in self.per_category.items()},
                               "per_house": {k: g.as_dict() for k, g in self.per_house.items()},
                               "episode_seconds": self.episode_seconds}
        if self.outcomes is not None:
            out["outcomes"] = dict(self.outcomes)
        return out


@dataclass(frozen=True)
class Relabelling:
    """Who rewrote a summary's failure split from its log (``objnav relabel``), at which commit."""

    command: str
    git_commit: str | None
    git_dirty: bool | None

    def as_dict(self) -> dict[str, Any]:
        return {"command": self.command, "git_commit": self.git_commit, "git_dirty": self.git_dirty}


@dataclass(frozen=True, kw_only=True)
class EvalSummary(EvalStats):
    """``summary.json``: an evaluation's numbers (:class:`EvalStats`) and what ran them, where.

    ``missing``: provenance fields the file it was read from lacked (a hand-made or early
    summary), left out again on write; ``extra``: keys this objnav does not know, kept (written
    last) so a rewrite such as ``objnav relabel`` loses nothing.
    """

    agent: str
    split: str
    profile: str | None = None
    seed: int | None = None
    episodes_per_scene: int | None = None  # None: every episode of each house
    checkpoint: str | None = None
    plan_digest: str | None = None  # the paired-episode digest: summaries with the same one are paired
    workers: int | None = None
    backend: str | None = None
    scenes: Mapping[str, Any] | None = None  # a user run's inputs (objnav.eval.user_episodes.identity)
    success_region: Mapping[str, int] | None = None  # a user run's episodes per success region
    command: str | None = None
    git_commit: str | None = None
    git_dirty: bool | None = None
    machine: Mapping[str, Any] | None = None  # objnav.eval.provenance.machine_info
    seconds: float | None = None  # the wall time of the call that wrote it
    relabelled: Relabelling | None = None
    missing: frozenset[str] = frozenset()
    extra: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_stats(cls, stats: EvalStats, **fields: Any) -> EvalSummary:
        """The summary of these numbers with ``fields`` (agent, split and the provenance)."""
        return cls(**{f.name: getattr(stats, f.name) for f in dataclasses.fields(EvalStats)}, **fields)

    def as_dict(self) -> dict[str, Any]:
        """summary.json's object, keys in the harness's order."""
        out: dict[str, Any] = {"agent": self.agent, "split": self.split}
        if "profile" not in self.missing:
            out["profile"] = self.profile
        out.update(self.stats_dict())
        for name in PROVENANCE_FIELDS[1:]:
            value = getattr(self, name)
            if name not in self.missing and not (value is None and name in WHEN_SET):
                out[name] = dict(value) if isinstance(value, Mapping) else value
        if self.relabelled is not None:
            out["relabelled"] = self.relabelled.as_dict()
        return {**out, **self.extra}

    @classmethod
    def from_dict(cls, doc: Any, path: Path | str) -> EvalSummary:
        """A summary.json's object; ``path`` names the file in errors."""
        if not isinstance(doc, dict):
            raise EvalError(f"{path}: not a summary (top level must be an object)", file=path)
        lacking = [k for k in REQUIRED if k not in doc]
        if lacking:
            raise EvalError(f"{path}: not an objnav summary (field '{lacking[0]}' missing)", file=path,
                            field=lacking[0])
        check = FieldCheck(path, EvalError)
        outcomes = check.optional(doc, "outcomes", lambda d, k: check.get(
            d, k, lambda v: isinstance(v, Mapping) and all(is_number(s) for s in v.values()),
            "a map of outcomes to shares"))
        provenance = {k: check.get(doc, k, lambda v, kinds=kinds: _fits(v, kinds), _kind_names(kinds))
                      for k, kinds in PROVENANCE_KINDS.items() if k in doc}
        known = {"agent", "split", *REQUIRED, "outcomes", "relabelled", *PROVENANCE_FIELDS}
        return cls(episodes=_count(doc, "episodes", check), **_stats(doc, SUMMARY_METRICS, check),
                   per_category=_groups(doc["per_category"], check.at("per_category")),
                   per_house=_groups(doc["per_house"], check.at("per_house")),
                   episode_seconds=check.number(doc, "episode_seconds"), outcomes=outcomes,
                   agent=check.text(doc, "agent"), split=check.text(doc, "split"),
                   **provenance, relabelled=_relabelling(doc.get("relabelled"), check),
                   missing=frozenset(k for k in PROVENANCE_FIELDS if k not in doc and k not in WHEN_SET),
                   extra={k: v for k, v in doc.items() if k not in known})


REQUIRED = ("agent", "split", "episodes", *SUMMARY_METRICS, "per_category", "per_house", "episode_seconds")
# What each provenance field may hold (None: null; a float field takes an int too).
PROVENANCE_KINDS: dict[str, tuple[type, ...]] = {
    "profile": (str,), "seed": (int,), "episodes_per_scene": (int,), "checkpoint": (str,), "plan_digest": (str,),
    "workers": (int,), "backend": (str,), "scenes": (dict,), "success_region": (dict,), "command": (str,),
    "git_commit": (str,), "git_dirty": (bool,), "machine": (dict,), "seconds": (int, float),
}


def _fits(value: Any, kinds: tuple[type, ...]) -> bool:
    """Null, or one of ``kinds`` (a bool is not an int here, unlike to Python)."""
    wrong_bool = isinstance(value, bool) and bool not in kinds
    return value is None or (not wrong_bool and isinstance(value, kinds))


def _kind_names(kinds: tuple[type, ...]) -> str:
    return " or ".join(k.__name__ for k in kinds) + " or null"


def _relabelling(doc: Any, check: FieldCheck) -> Relabelling | None:
    if doc is None:
        return None
    inner = check.at("relabelled")
    if not isinstance(doc, Mapping) or not isinstance(doc.get("command"), str):
        raise inner.wrong('{"command", "git_commit", "git_dirty"}', doc)
    return Relabelling(doc["command"], inner.get(doc, "git_commit", lambda v: _fits(v, (str,)), "str or null", None),
                       inner.get(doc, "git_dirty", lambda v: _fits(v, (bool,)), "bool or null", None))


def load_summary(path: Path | str) -> EvalSummary:
    """Read a summary.json (or an evaluation folder's), with errors naming the file and the field."""
    path = Path(path)
    if path.is_dir():
        path = path / SUMMARY_FILE
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise EvalError(f"{path}: summary not found") from err
    except ValueError as err:
        raise EvalError(f"{path}: not valid JSON: {err}") from err
    return EvalSummary.from_dict(doc, path)
