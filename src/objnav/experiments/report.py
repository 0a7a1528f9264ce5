"""Write a table of the paper: Markdown (and JSON) in its layout, a bar chart, learning curves.

Every row is a summary of the same val episodes (checked by the plan digest). Beside the
means and their 95% bootstrap intervals the page gives, for each other row, the paired
difference from ours (per-episode differences, bootstrapped), and the paper's own numbers.
"""

from __future__ import annotations

import dataclasses
import json
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from objnav.eval.plan import EpisodeKey, EvalError
from objnav.eval.provenance import git_commit, machine_info
from objnav.eval.results import (FAILURE_COLUMNS, episode_records, evaluated_checkpoint, format_stat, load_summary,
                                 metric_stat, paired_difference)
from objnav.eval.summary import EvalSummary, MetricStat
from objnav.experiments.seeds import seed_chart, seed_lines, seed_summary
from objnav.experiments.specs import METRICS, PAPER_NUMBERS, Budget, Part, TableSpec
from objnav.fileio import atomic_path, atomic_write_text
from objnav.train.metrics_log import METRICS_FILE, TrainingSummary, read_metrics, summarize_training

BAR_FIGURE_SIZE = (11.0, 4.2)
BAR_LABEL_CHARS = 30  # a bar's name is wrapped at this many characters a line
CURVE_FIGURE_SIZE = (11.0, 4.2)
# Rounds averaged in the training-success curve: one round's 20-episode window alone swings by 0.3.
TRAIN_SUCCESS_ROUNDS = 25
LEGEND_SPACE = 0.14  # bottom fraction of the curves figure kept for the shared legend
DPI = 110
PROVENANCE_HEADING = "## How this was made"
OUTCOME_COLUMNS = {"success": "Success", **FAILURE_COLUMNS}  # the failure split's columns, as `objnav compare`'s


@dataclasses.dataclass(frozen=True)
class TableRow:
    """One row of a table: its part, its evaluation's summary and per-episode records, and
    where they lie (``result``: the runner's ``PartResult``)."""

    part: Part
    summary: EvalSummary
    records: Mapping[EpisodeKey, Mapping[str, Any]]
    result: Any = None


def _rows(spec: TableSpec, results: Sequence[Any]) -> list[TableRow]:
    rows = [TableRow(res.part, load_summary(res.summary_path), episode_records(res.summary_path), res)
            for res in results]
    first = rows[0].summary
    for row in rows[1:]:
        s = row.summary
        if (s.split, s.plan_digest) != (first.split, first.plan_digest):
            raise EvalError(f"{row.result.summary_path}: not the same episodes as "
                            f"{rows[0].result.summary_path}; the table needs paired trials")
    return rows


def _average_records(rows: Sequence[TableRow]) -> dict[Any, dict[str, float]]:
    """Each episode's metrics averaged over the rows (the rows are paired trials)."""
    return {k: {m: sum(float(r.records[k][m]) for r in rows) / len(rows) for m, _ in METRICS}
            for k in rows[0].records}


def _average(rows: Sequence[TableRow]) -> dict[str, MetricStat]:
    """Per-episode mean over the rows, then the bootstrap: the Average row of Table II."""
    records = _average_records(rows)
    return {m: metric_stat([r[m] for r in records.values()]) for m, _ in METRICS}


def _difference(a: TableRow, b: TableRow, metric: str) -> MetricStat:
    return paired_difference(a.records, b.records, metric)


def _table_lines(spec: TableSpec, rows: list[TableRow], average: Mapping[str, MetricStat] | None,
                 partial: bool = False) -> list[str]:
    head = f"| {spec.first_column} | " + " | ".join(name for _, name in METRICS) + " |"
    lines = [head, "|---|" + "---|" * len(METRICS)]
    main = [r for r in rows if not r.part.reference]
    refs = [r for r in rows if r.part.reference]
    for r in main:
        bold = r.part.name == spec.ours and not spec.average_row
        label = f"**{r.part.label}**" if bold else r.part.label
        lines.append(f"| {label} | " + " | ".join(format_stat(r.summary.stat(m)) for m, _ in METRICS) + " |")
    if average is not None:
        label = f"**Average** (of the {len(main)} rows above)" if partial else "**Average**"
        lines.append(f"| {label} | " + " | ".join(format_stat(average[m]) for m, _ in METRICS) + " |")
    for r in refs:
        lines.append(f"| *{r.part.label}* (not in the paper) | "
                     + " | ".join(format_stat(r.summary.stat(m)) for m, _ in METRICS) + " |")
    return lines


def _spread_lines(spec: TableSpec, rows: list[TableRow]) -> list[str]:
    """Table II: how far each split lies from the splits' mean, per episode, and their range."""
    main = [r for r in rows if not r.part.reference]
    if len(main) < 2:
        return []
    mean = _average_records(main)
    lines = ["", f"Spread over the {len(main)} splits: each split minus the mean of the splits, per episode "
             "(mean [95% CI]; an interval that excludes 0 is a split these episodes tell apart):", "",
             f"| {spec.first_column} minus the mean | " + " | ".join(name for _, name in METRICS) + " |",
             "|---|" + "---|" * len(METRICS)]
    for r in main:
        lines.append(f"| {r.part.label} | " + " | ".join(format_stat(paired_difference(r.records, mean, m))
                                                         for m, _ in METRICS) + " |")
    means = {m: [float(r.summary.stat(m).mean) for r in main] for m, _ in METRICS}
    lines += ["", "Range of the splits' means (max minus min): "
              + ", ".join(f"{name.split(' ')[0]} {max(v) - min(v):.3f} ({min(v):.3f} to {max(v):.3f})"
                          for (m, name), v in zip(METRICS, means.values())) + "."]
    return lines


def _difference_lines(spec: TableSpec, rows: list[TableRow]) -> list[str]:
    if spec.average_row:
        return _spread_lines(spec, rows)
    ours = next((r for r in rows if r.part.name == spec.ours), None)
    others = [r for r in rows if r.part.name != spec.ours]
    if ours is None or not others:
        return []
    lines = ["", "Paired differences, ours minus each row, per episode (mean [95% CI]; "
             "an interval that excludes 0 is a difference these episodes resolve):", "",
             "| Ours minus | " + " | ".join(name for _, name in METRICS) + " |",
             "|---|" + "---|" * len(METRICS)]
    for r in others:
        lines.append(f"| {r.part.label} | "
                     + " | ".join(format_stat(_difference(ours, r, m)) for m, _ in METRICS) + " |")
    return lines


def _outcome_lines(rows: list[TableRow]) -> list[str]:
    """How every row's episodes end (fractions of its episodes; the failure split of the
    task's metrics: a STOP more than 1 m from the target, a target in view but never
    reached, the step limit while still exploring)."""
    lines = ["", "How the episodes end (fraction of each row's episodes):", "",
             "| Row | " + " | ".join(OUTCOME_COLUMNS.values()) + " |", "|---|" + "---:|" * len(OUTCOME_COLUMNS)]
    for r in rows:
        outcomes = r.summary.outcomes or {}
        cells = [f"{outcomes[o]:.3f}" if o in outcomes else "n/a" for o in OUTCOME_COLUMNS]
        lines.append(f"| {r.part.label} | " + " | ".join(cells) + " |")
    return lines


@dataclasses.dataclass(frozen=True)
class _Run:
    """One training run of the table: the first row that names it, its metrics log and totals."""

    label: str
    metrics: list[dict[str, Any]]
    summary: TrainingSummary | None


def _training_runs(rows: list[TableRow]) -> dict[Path, _Run]:
    """Each training run once (a row evaluating another row's run adds none), its metrics log
    read once, from its copy beside the table (``PartResult.training_files``)."""
    runs: dict[Path, _Run] = {}
    for r in rows:
        res = r.result
        if res.run_dir is not None and res.run_dir not in runs:
            metrics = read_metrics(res.training_files / METRICS_FILE) if res.training_files is not None else []
            runs[res.run_dir] = _Run(r.part.label, metrics, summarize_training(metrics))
    return runs


def _training_lines(training: dict[Path, _Run]) -> list[str]:
    """Each learned row's training (:func:`_training_runs`): frames, updates, time, speed and
    training success by quarter."""
    runs = [(run.label, run.summary) for run in training.values() if run.summary is not None]
    if not runs:
        return []
    lines = ["", "Training (each run's metrics.csv; updates: DrQ's learning steps, PPO's rollout updates of "
             "several epochs each; training success: the mean over the rounds of each quarter of the run's "
             "frames, on its train houses):", "",
             "| Row | Frames | Updates | Minutes | Frames/s | Train success by quarter |",
             "|---|---:|---:|---:|---:|---|"]
    for label, t in runs:
        quarters = " / ".join("n/a" if q is None else f"{q:.2f}" for q in t.success_by_quarter)
        minutes = t.running_s / 60
        lines.append(f"| {label} | {t.frames} | {t.updates} | {minutes:.1f} | {t.frames_per_s:.1f} | {quarters} |")
    return lines


def _paper_lines(spec: TableSpec) -> list[str]:
    lines = ["", "The paper's numbers (Gibson val, 1000 episodes; another simulator, so an ordering to "
             "compare, not a target):", "", f"| {spec.first_column} | Success | SPL | DTS (m) |", "|---|---|---|---|"]
    lines += [f"| {n} | {s:.3f} | {p:.3f} | {d:.3f} |" for n, s, p, d in PAPER_NUMBERS[spec.paper_table or spec.name]]
    return lines


def _provenance_lines(rows: list[TableRow], training: dict[Path, _Run], profile: str, command: str,
                      episodes_per_scene: int | None) -> list[str]:
    commit = git_commit()
    machine = machine_info()
    s0 = rows[0].summary
    lines = ["", PROVENANCE_HEADING, "",
             f"- command: `{command}`",
             f"- git commit: `{commit['git_commit']}`" + (" (with uncommitted changes)" if commit["git_dirty"] else ""),
             f"- machine: {machine['processor']}, {machine['cpus']} CPUs, {machine['platform']}, "
             f"Python {machine['python']}, torch {machine['torch']} (where the table was written; each "
             "summary.json records its own)",
             f"- profile `{profile}`; {s0.episodes} paired {s0.split} episodes "
             f"({'all' if episodes_per_scene is None else f'the first {episodes_per_scene}'} of each house), "
             f"digest `{s0.plan_digest}`",
             "- intervals: 95% percentile bootstrap of the mean over episodes (10000 resamples)", ""]
    for r in rows:
        res = r.result
        where = f"`{res.summary_path.parent}`"
        if res.run_dir is not None:
            summary = training[res.run_dir].summary
            wall = f", {summary.running_s / 3600:.2f} h of training" if summary and summary.running_s else ""
            # Where it trained, as the evaluation recorded it (this machine's runs folder may be another).
            checkpoint = evaluated_checkpoint(res.summary_path.parent)
            trained_in = res.run_dir if checkpoint is None else checkpoint.parent
            where += f", trained {res.frames} frames in `{trained_in}`{wall} (result: its last.pt, never picked on val)"
        lines.append(f"- {r.part.label}: {where}")
    return lines


def _bar_chart(spec: TableSpec, rows: list[TableRow], path: Path, heading: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=BAR_FIGURE_SIZE, dpi=DPI)
    # Horizontal bars sharing one axis of row names: rotated under vertical bars, long names
    # ran into the neighbouring panel.
    axes = fig.subplots(1, len(METRICS), sharey=True)
    labels = [textwrap.fill(r.part.label, BAR_LABEL_CHARS) for r in rows]
    for ax, (metric, name) in zip(axes, METRICS):
        stats = [r.summary.stat(metric) for r in rows]
        means = [st.mean for st in stats]
        # Error bars from the CI bounds; a missing bound (under 2 episodes) draws none.
        lo = [st.mean - (st.ci_low if st.ci_low is not None else st.mean) for st in stats]
        hi = [(st.ci_high if st.ci_high is not None else st.mean) - st.mean for st in stats]
        colors = ["tab:orange" if r.part.name == spec.ours else
                  ("tab:gray" if r.part.reference else "tab:blue") for r in rows]
        ax.barh(range(len(rows)), means, xerr=[lo, hi], capsize=3, color=colors)
        ax.set_title(name)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(rows)), labels, fontsize="small")
    axes[0].invert_yaxis()  # the table's first row on top (shared by every panel)
    fig.suptitle(f"{heading} (95% CI)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _curves(training: dict[Path, _Run], path: Path, heading: str) -> bool:
    """Val success / SPL (periodic evaluations) and training success of each learned row."""
    from matplotlib.figure import Figure

    from objnav.train.curve import frames_axis

    learned = [run for run in training.values() if run.metrics]  # one curve per training run
    if not learned:
        return False
    fig = Figure(figsize=CURVE_FIGURE_SIZE, dpi=DPI)
    axes = fig.subplots(1, 3)
    for run in learned:
        for ax, key, style in ((axes[0], "eval_success", "o-"), (axes[1], "eval_spl", "o-"),
                               (axes[2], "train_success", "-")):
            pts = [(m["frames"], m[key]) for m in run.metrics if m.get(key) is not None]
            if pts:
                ys = [float(p[1]) for p in pts]
                ys = _trailing_mean(ys, TRAIN_SUCCESS_ROUNDS) if key == "train_success" else ys
                ax.plot([p[0] for p in pts], ys, style, markersize=3, label=run.label)
    titles = ("val success (periodic)", "val SPL (periodic)",
              f"training success (mean of {TRAIN_SUCCESS_ROUNDS} rounds)")
    for ax, title in zip(axes, titles):
        ax.set_title(title, fontsize="medium")
        frames_axis(ax)
        ax.grid(alpha=0.3)
    # One legend under the three panels: inside them it hid the curves.
    handles, labels = max((ax.get_legend_handles_labels() for ax in axes), key=lambda hl: len(hl[0]))
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 3), fontsize="small", frameon=False)
    fig.suptitle(f"{heading}: learning curves")
    fig.tight_layout(rect=(0.0, LEGEND_SPACE, 1.0, 1.0))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return True


def _trailing_mean(values: list[float], n: int) -> list[float]:
    """Mean of each value and the up to ``n - 1`` before it (a curve that starts at the first point)."""
    sums = np.cumsum([0.0, *values])
    return [float(sums[i + 1] - sums[max(0, i + 1 - n)]) / (i + 1 - max(0, i + 1 - n)) for i in range(len(values))]


def _budget_line(spec: TableSpec, frames_per_run: int | None) -> str:
    if frames_per_run is None:
        return ""
    where = ("`experiment.ablation_frames`, one budget for every run of Tables II and III; Table I trains "
             "`train.total_frames`" if spec.budget is Budget.ABLATION else "`train.total_frames`")
    return f"Every trained row: {frames_per_run} training frames ({where}), fixed before any run."


def _pending_lines(done: int, pending: Sequence[tuple[str, str]]) -> list[str]:
    """The banner of a table written before all its rows are in (``--so-far``)."""
    if not pending:
        return []
    waiting = "; ".join(f"{label} ({state})" for label, state in pending)
    return [f"**In progress: {done} of {done + len(pending)} rows.** Not in the table yet: {waiting}. "
            "The rows below are final; the table is complete once the command runs without `--so-far`.", ""]


def write_report(spec: TableSpec, results: Sequence[Any], out: Path, *, profile: str, command: str,
                 episodes_per_scene: int | None, frames_per_run: int | None = None,
                 pending: Sequence[tuple[str, str]] = ()) -> Path:
    """Write ``<out>/<table>.md``, ``.json``, ``_bars.png`` and ``_curves.png`` (and ``_groups.png``
    for a table of seed groups); returns the .md path.

    ``pending``: (label, state) of rows not done yet, for a table written with the rows that
    are (``objnav experiment --so-far``); an average row then averages those rows only.
    """
    rows = _rows(spec, results)
    average = _average([r for r in rows if not r.part.reference]) if spec.average_row else None
    title = spec.title + (f" ({len(rows)} of {len(rows) + len(pending)} rows so far)" if pending else "")
    bars, curves = out / f"{spec.name}_bars.png", out / f"{spec.name}_curves.png"
    _bar_chart(spec, rows, bars, title)
    training = _training_runs(rows)
    has_curves = _curves(training, curves, title)
    budget = _budget_line(spec, frames_per_run)
    lines = [f"# {title}", "", f"Profile `{profile}`. Regenerate with `{command}`.", ""]
    lines += _pending_lines(len(rows), pending)
    lines += [budget, ""] if budget else []
    lines += _table_lines(spec, rows, average, partial=bool(pending))
    lines += _difference_lines(spec, rows)
    seeds = seed_summary(spec, {r.part.name: r.summary for r in rows})
    lines += seed_lines(seeds)
    if seeds is not None:
        groups_png = out / f"{spec.name}_groups.png"
        seed_chart(seeds, groups_png, title, BAR_FIGURE_SIZE, DPI)
        lines += ["", f"![seeds of each group]({groups_png.name})"]
    lines += _outcome_lines(rows)
    lines += _training_lines(training)
    lines += _paper_lines(spec)
    lines += ["", f"![bars]({bars.name})"] + ([f"![curves]({curves.name})"] if has_curves else [])
    lines += _provenance_lines(rows, training, profile, command, episodes_per_scene)
    md = out / f"{spec.name}.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    doc = {"table": spec.name, "profile": profile, "command": command, "frames_per_run": frames_per_run, **git_commit(),
           "complete": not pending, "pending": [{"label": label, "state": state} for label, state in pending],
           "rows": [{"part": r.part.name, "label": r.part.label, "reference": r.part.reference,
                     "summary": str(r.result.summary_path), "frames": r.result.frames,
                     **{m: r.summary.stat(m).as_dict() for m, _ in METRICS}} for r in rows],
           "training": [{"label": run.label, **dataclasses.asdict(run.summary)} for run in training.values()
                        if run.summary is not None],
           "average": None if average is None else {m: stat.as_dict() for m, stat in average.items()},
           **({} if seeds is None else {"seeds": seeds.as_dict()})}
    atomic_write_text(out / f"{spec.name}.json", json.dumps(doc, indent=1) + "\n")
    return md
