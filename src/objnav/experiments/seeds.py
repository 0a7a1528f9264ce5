"""Rows that are seeds of one setting, summarised over their seeds (the seeds table).

One training run per row decides nothing when seeds of one config spread by more than the
gaps between configs (results/paper/seed_spread.md: sd 0.043 of success over three DrQ
seeds). Here each group's seeds are the sample: the mean over seeds with Student's t
interval, and the difference of two groups with Welch's interval (seeds of different
groups are independent runs). Each seed's value is its mean over the same paired val
episodes, so the seed spread already holds one evaluation's episode noise. A fixed row
(frontier) is one evaluation; its own episode noise (about 0.016 of success over 1000
episodes) is left out of the group-minus-fixed interval, which is said beside it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from scipy import stats as scipy_stats

from objnav.eval.summary import EvalStats, MetricStat
from objnav.experiments.specs import METRICS, TableSpec
from objnav.fileio import atomic_path
from objnav.task.metrics import CONFIDENCE

OURS_COLOUR, OTHER_COLOUR = "tab:orange", "tab:blue"  # the bar chart's colours
SEED_SPREAD_Y = 0.4  # a group's seeds spread over this much of its row, so equal values stay visible
FIXED_STYLES = ("--", ":", "-.")


@dataclass(frozen=True)
class SeedMean:
    """A group's mean over its seeds, their standard deviation (n - 1) and the t interval of the mean
    (None: under 2 seeds)."""

    n: int
    mean: float
    sd: float | None
    ci_low: float | None
    ci_high: float | None

    def as_dict(self) -> dict[str, Any]:
        return {"n": self.n, "mean": self.mean, "sd": self.sd, "ci95": [self.ci_low, self.ci_high]}


@dataclass(frozen=True)
class WelchDifference:
    """One group's mean over seeds minus another's, Welch's interval and its Welch-Satterthwaite df
    (None: under 2 seeds a side, or no spread)."""

    mean: float
    ci_low: float | None
    ci_high: float | None
    df: float | None

    def as_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "ci95": [self.ci_low, self.ci_high], "df": self.df}


class _Interval(Protocol):
    mean: float
    ci_low: float | None
    ci_high: float | None


def seed_mean(values: Sequence[float]) -> SeedMean:
    """Mean over seeds, its standard deviation (n - 1) and the t interval of the mean."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return SeedMean(n, mean, None, None, None)
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(scipy_stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sd / math.sqrt(n)
    return SeedMean(n, mean, sd, mean - half, mean + half)


def welch_difference(a: Sequence[float], b: Sequence[float]) -> WelchDifference:
    """mean(a) - mean(b) with Welch's t interval (unequal spreads, Welch-Satterthwaite df)."""
    diff = sum(a) / len(a) - sum(b) / len(b)
    sd_a, sd_b = seed_mean(a).sd, seed_mean(b).sd
    if sd_a is None or sd_b is None:  # under 2 seeds a side
        return WelchDifference(diff, None, None, None)
    va, vb = sd_a ** 2 / len(a), sd_b ** 2 / len(b)
    se = math.sqrt(va + vb)
    if se == 0.0:
        return WelchDifference(diff, diff, diff, None)
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    half = float(scipy_stats.t.ppf(0.5 + CONFIDENCE / 2, df)) * se
    return WelchDifference(diff, diff - half, diff + half, df)


def minus_fixed(a: Sequence[float], value: float) -> MetricStat:
    """mean(a) - ``value`` with the t interval of a's mean (``value`` taken as exact)."""
    m = seed_mean(a)
    lo, hi = m.ci_low, m.ci_high
    return MetricStat(m.mean - value, None if lo is None else lo - value, None if hi is None else hi - value)


def _cell(stat: _Interval) -> str:
    lo, hi = stat.ci_low, stat.ci_high
    if lo is None:
        return f"{stat.mean:.3f}"
    return f"{stat.mean:.3f} [{lo:.3f}, {hi:.3f}]"


def group_values(summaries: Mapping[str, EvalStats], names: Sequence[str], metric: str) -> list[float]:
    """Each named row's mean of ``metric``, in the names' order (rows not done left out)."""
    return [float(summaries[n].stat(metric).mean) for n in names if n in summaries]


@dataclass(frozen=True)
class SeedSummary:
    """A table of seed groups over their seeds (:func:`seed_summary`), by group label and metric."""

    values: Mapping[str, Mapping[str, list[float]]]  # each group's per-seed means, in seed order (for the picture)
    fixed: Mapping[str, Mapping[str, float]]  # each fixed row's means, by its label
    groups: Mapping[str, Mapping[str, SeedMean]]
    ours_minus: Mapping[str, Mapping[str, WelchDifference]]
    minus_fixed: Mapping[str, Mapping[str, MetricStat]]  # by "<group> minus <fixed row>"

    def as_dict(self) -> dict[str, Any]:
        """The table JSON's ``seeds`` object."""
        def stats(by: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
            return {label: {m: s.as_dict() for m, s in by_metric.items()} for label, by_metric in by.items()}

        return {"values": {k: dict(v) for k, v in self.values.items()},
                "fixed": {k: dict(v) for k, v in self.fixed.items()},
                "groups": stats(self.groups), "ours_minus": stats(self.ours_minus),
                "minus_fixed": stats(self.minus_fixed)}


def seed_summary(spec: TableSpec, summaries: Mapping[str, EvalStats]) -> SeedSummary | None:
    """Each group over its seeds, ours minus each other group, each group minus each fixed row
    (``summaries``: the rows done, by part name; None for a table without seed groups)."""
    if not spec.seed_groups:
        return None
    labels = {p.name: p.label for p in spec.parts}
    groups = {label: {m: group_values(summaries, names, m) for m, _ in METRICS} for label, names in spec.seed_groups}
    ours_label = spec.seed_groups[0][0]
    fixed = [n for n in spec.fixed_rows if n in summaries]
    return SeedSummary(
        values=groups,
        fixed={labels[n]: {m: float(summaries[n].stat(m).mean) for m, _ in METRICS} for n in fixed},
        groups={label: {m: seed_mean(v) for m, v in values.items() if v} for label, values in groups.items()},
        ours_minus={label: {m: welch_difference(groups[ours_label][m], groups[label][m]) for m, _ in METRICS
                            if groups[ours_label][m] and groups[label][m]}
                    for label in groups if label != ours_label},
        minus_fixed={f"{label} minus {labels[n]}": {
            m: minus_fixed(groups[label][m], float(summaries[n].stat(m).mean))
            for m, _ in METRICS if groups[label][m]} for label in groups for n in fixed},
    )


def seed_lines(summary: SeedSummary | None) -> list[str]:
    """The Markdown of :func:`seed_summary` (nothing for a table without seed groups)."""
    if summary is None:
        return []
    head = " | ".join(name for _, name in METRICS)
    lines = ["", f"Over the seeds: each group's seeds as the sample, mean [{CONFIDENCE:.0%} t interval of the mean] "
             "(each seed's value is its mean over the paired val episodes):", "",
             f"| Group | Seeds | {head} | sd of success |", "|---|---:|" + "---|" * len(METRICS) + "---:|"]
    for label, by_metric in summary.groups.items():
        success = by_metric.get("success")
        n = success.n if success else 0
        sd = "n/a" if not success or success.sd is None else f"{success.sd:.3f}"
        lines.append(f"| {label} | {n} | " + " | ".join(_cell(by_metric[m]) if m in by_metric else "n/a"
                                                       for m, _ in METRICS) + f" | {sd} |")
    lines += _labelled_rows(f"Ours minus each other group over seeds (Welch's {CONFIDENCE:.0%} interval; one that "
                            "excludes 0 is a difference these seeds resolve):", "Ours minus", summary.ours_minus)
    lines += _labelled_rows(f"Each group minus a fixed row ({CONFIDENCE:.0%} t interval of the group's mean; the "
                            "fixed row's own episode noise, about 0.016 of success, is not in it):", "Difference",
                            summary.minus_fixed)
    return lines


def _labelled_rows(title: str, first_column: str, entries: Mapping[str, Mapping[str, _Interval]]) -> list[str]:
    """A titled Markdown table of one labelled row per entry, a cell per metric."""
    if not entries:
        return []
    lines = ["", title, "", f"| {first_column} | " + " | ".join(name for _, name in METRICS) + " |",
             "|---|" + "---|" * len(METRICS)]
    for label, by_metric in entries.items():
        lines.append(f"| {label} | " + " | ".join(_cell(by_metric[m]) if m in by_metric else "n/a"
                                                 for m, _ in METRICS) + " |")
    return lines


def seed_chart(summary: SeedSummary, path: Path, heading: str, figsize: tuple[float, float], dpi: int) -> None:
    """Every seed of each group as a dot, the group's mean with its t interval as a bar, and
    each fixed row as a dashed line: the picture that says whether the groups are told apart."""
    from matplotlib.figure import Figure

    groups = list(summary.values)
    fig = Figure(figsize=figsize, dpi=dpi)
    axes = fig.subplots(1, len(METRICS), sharey=True)
    for ax, (metric, name) in zip(axes, METRICS):
        for i, label in enumerate(groups):
            values = summary.values[label][metric]
            if not values:
                continue
            colour = OURS_COLOUR if i == 0 else OTHER_COLOUR
            offsets = [SEED_SPREAD_Y * (k / max(1, len(values) - 1) - 0.5) for k in range(len(values))]
            ax.plot(values, [i + o for o in offsets], "o", color=colour, alpha=0.6, markersize=4)
            stat = summary.groups[label][metric]
            lo, hi = stat.ci_low, stat.ci_high
            err = None if lo is None or hi is None else [[stat.mean - lo], [hi - stat.mean]]
            ax.errorbar([stat.mean], [i], xerr=err, fmt="D", color="black", capsize=4, markersize=5)
        for k, (label, by_metric) in enumerate(summary.fixed.items()):
            ax.axvline(by_metric[metric], color="tab:gray", linestyle=FIXED_STYLES[k % len(FIXED_STYLES)],
                       label=label)
        ax.set_title(name)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(groups)), groups)
    axes[0].set_ylim(len(groups) - 0.5, -0.5)  # the first group on top, each row its seeds' height
    if summary.fixed:
        axes[-1].legend(fontsize="small", loc="best")
    fig.suptitle(f"{heading}: dots are seeds, diamonds their mean ({CONFIDENCE:.0%} t interval)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
