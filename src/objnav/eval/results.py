"""Evaluation results: the append-only episode log, summaries with 95% CIs, Markdown tables.

``episodes.jsonl`` holds one JSON object per finished episode, written with a single
``write`` on an ``O_APPEND`` descriptor, so a killed run loses at most the line being
written (no fsync: that survives the process, not a power cut, and costs ~5 ms a line).
A truncated last line is dropped (with a warning) when the log is read back, and cut off
before anything is appended. Everything in ``summary.json`` is
recomputed from the log, so a resumed run and a full run give the same summary.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from objnav.eval.plan import EpisodeKey, EvalError
# The typed summary (objnav.eval.summary), also read from here: load_summary, MetricStat, ...
from objnav.eval.summary import (SUMMARY_FILE, SUMMARY_METRICS, TABLE_METRICS, EvalStats, EvalSummary,  # noqa: F401
                                 GroupStats, MetricStat, load_summary)
from objnav.fileio import append_bytes, atomic_write_bytes
from objnav.task.metrics import EpisodeResult, Outcome, summarize
from objnav.task.habitat_episodes import VIEW_POINT_SUCCESS_M

LOG = logging.getLogger("objnav.eval")

# One line of episodes.jsonl: these keys, in this order.
RECORD_FIELDS = (
    "episode_id", "scene_id", "category", "success", "spl", "softspl", "dts", "path_length",
    "collisions", "steps", "start_distance", "stop_called", "seconds",
)
# Written when known, never required: logs from before the failure split lack them.
OPTIONAL_RECORD_FIELDS = ("target_seen", "outcome")
DIGITS = 3  # Markdown tables: metrics are fractions or metres; 1e-3 is far below any CI
SECONDS_DIGITS = 3
FAILURE_COLUMNS = {  # compare_table's failure-split columns
    Outcome.FALSE_POSITIVE_STOP.value: "False-positive stop",
    Outcome.SEEN_NOT_REACHED.value: "Seen, not reached",
    Outcome.TIMEOUT_EXPLORING.value: "Timeout exploring",
}
OUTCOME_NAMES = {
    Outcome.SUCCESS.value: "success",
    Outcome.FALSE_POSITIVE_STOP.value: "false-positive stop (STOP away from the target)",
    Outcome.SEEN_NOT_REACHED.value: "target seen but not reached",
    Outcome.TIMEOUT_EXPLORING.value: "timeout while exploring (target never in view)",
}


def make_record(result: EpisodeResult, seconds: float) -> dict[str, Any]:
    """The log line of an ended episode (:meth:`objnav.task.env.ObjectNavEnv.episode_result`)."""
    return {
        "episode_id": result.episode_id,
        "scene_id": result.scene_id,
        "category": result.category,
        "success": result.success,
        "spl": result.spl,
        "softspl": result.softspl,
        "dts": result.dts,
        "path_length": result.path_length_m,
        "collisions": result.collisions,
        "steps": result.steps,
        "start_distance": result.start_distance_m,
        "stop_called": result.called_stop,
        "seconds": round(float(seconds), SECONDS_DIGITS),
        "target_seen": result.target_seen,
        "outcome": result.outcome.value,
    }


def record_key(record: Mapping[str, Any]) -> EpisodeKey:
    return (str(record["scene_id"]), str(record["episode_id"]))


class EpisodeLog:
    """``episodes.jsonl``: read back what a previous run finished, append new episodes."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    def read(self, repair: bool = False) -> list[dict[str, Any]]:
        """Complete records in file order; a bad line in the middle is an error naming it.

        A truncated last line (no newline, or not JSON) is the trace of an interrupted
        write: it is ignored with a warning, and cut off the file when ``repair``.
        """
        if not self.path.is_file():
            return []
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete, tail = lines[:-1], lines[-1]  # tail: bytes after the last newline
        records: list[dict[str, Any]] = []
        good_bytes = 0
        for i, raw in enumerate(complete, start=1):
            if not raw.strip():
                good_bytes += len(raw) + 1
                continue
            record = self._parse(raw, i)
            if record is None:
                if i == len(complete) and not tail.strip():
                    tail = raw  # the last line is broken: treat like a truncated tail
                    break
                raise EvalError(f"{self.path}: line {i} is not a complete episode record; "
                                "fix or delete the line, or run with --overwrite")
            records.append(record)
            good_bytes += len(raw) + 1
        if tail.strip():
            LOG.warning("%s: ignoring a truncated last line (%d bytes) left by an interrupted run",
                        self.path, len(tail))
            if repair:
                with open(self.path, "r+b") as fh:
                    fh.truncate(good_bytes)
        return records

    def _parse(self, raw: bytes, line: int) -> dict[str, Any] | None:
        try:
            record = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return None
        if not isinstance(record, dict):
            return None
        missing = [f for f in RECORD_FIELDS if f not in record]
        if missing:
            raise EvalError(f"{self.path}: line {line} lacks field '{missing[0]}'")
        return record

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one record as one line (one write on an O_APPEND descriptor)."""
        append_bytes(self.path, record_line(record), "the episodes before it are kept; rerun the same command to continue")


def record_line(record: Mapping[str, Any]) -> bytes:
    """A record as its line of episodes.jsonl: the known fields in their order, then a newline."""
    fields = RECORD_FIELDS + tuple(k for k in OPTIONAL_RECORD_FIELDS if k in record)
    return (json.dumps({k: record[k] for k in fields}, allow_nan=False) + "\n").encode("utf-8")


def metric_stat(values: Sequence[float]) -> MetricStat:
    """Mean and 95% interval of per-episode values (percentile bootstrap; no bounds below 2 episodes)."""
    return MetricStat.of(summarize([float(v) for v in values]))


def _group_stats(records: Sequence[Mapping[str, Any]]) -> GroupStats:
    return GroupStats(len(records), **{key: metric_stat([float(r[key]) for r in records]) for key in TABLE_METRICS})


def _grouped(records: Sequence[Mapping[str, Any]], field: str) -> dict[str, GroupStats]:
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(str(r[field]), []).append(r)
    return {name: _group_stats(groups[name]) for name in sorted(groups)}


def summarize_records(records: Sequence[Mapping[str, Any]]) -> EvalStats:
    """The numbers of summary.json: overall, per category and per house, with 95% CIs."""
    if not records:
        raise EvalError("no finished episodes to summarise")
    outcomes = None
    if all("outcome" in r for r in records):
        outcomes = {o.value: sum(r["outcome"] == o.value for r in records) / len(records) for o in Outcome}
    return EvalStats(len(records), **{key: metric_stat([float(r[key]) for r in records]) for key in SUMMARY_METRICS},
                     per_category=_grouped(records, "category"), per_house=_grouped(records, "scene_id"),
                     episode_seconds=round(sum(float(r["seconds"]) for r in records), SECONDS_DIGITS),
                     outcomes=outcomes)


def write_summary(out_dir: Path, summary: EvalSummary) -> None:
    """Write summary.json and summary.md atomically."""
    text = json.dumps(summary.as_dict(), indent=1, allow_nan=False) + "\n"
    atomic_write_bytes(out_dir / SUMMARY_FILE, text.encode())
    atomic_write_bytes(out_dir / "summary.md", (summary_markdown(summary) + "\n").encode("utf-8"))


def format_stat(stat: MetricStat, digits: int = DIGITS) -> str:
    """``0.412 [0.381, 0.443]``: the mean and its 95% CI (``n/a`` bounds below 2 episodes)."""
    if stat.ci_low is None or stat.ci_high is None:
        return f"{stat.mean:.{digits}f} [n/a]"
    return f"{stat.mean:.{digits}f} [{stat.ci_low:.{digits}f}, {stat.ci_high:.{digits}f}]"


def _group_table(title: str, groups: Mapping[str, GroupStats]) -> list[str]:
    rows = [f"### {title}", "", "| | Episodes | Success | SPL | SoftSPL | DTS (m) |", "|---|---|---|---|---|---|"]
    for name, g in groups.items():
        rows.append(f"| {name} | {g.episodes} | " + " | ".join(format_stat(g.stat(k)) for k in TABLE_METRICS) + " |")
    return rows + [""]


def summary_markdown(summary: EvalSummary) -> str:
    """A readable page with the same numbers as summary.json (means and 95% CIs)."""
    per = summary.episodes_per_scene
    which = "every episode of each house" if per is None else f"first {per} per house"
    relabelled = summary.relabelled
    lines = [
        f"# Evaluation: {summary.agent} on {summary.split}",
        "",
        f"- profile: {summary.profile}, seed: {summary.seed}, episodes: {summary.episodes}"
        f" ({which})",
        f"- paired-episode digest: `{summary.plan_digest}`",
        *([f"- success regions (episodes): {dict(summary.success_region)} (view points: Habitat's, within "
           f"{VIEW_POINT_SUCCESS_M} m; instances: within the success distance of the labelled goal objects)"]
          if summary.success_region is not None else []),
        f"- git commit: `{summary.git_commit}`{' (with uncommitted changes)' if summary.git_dirty else ''}"
        f"; wall time {summary.seconds} s",
        *([f"- failure split relabelled from the episode log by `{relabelled.command}` at commit "
           f"`{relabelled.git_commit}`"] if relabelled is not None else []),
        "- intervals: 95% percentile-bootstrap confidence intervals of the mean (10000 resamples)",
        "",
        "| Metric | Mean [95% CI] |",
        "|---|---|",
    ]
    names = {"success": "Success", "spl": "SPL", "softspl": "SoftSPL", "dts": "DTS (m, geodesic)",
             "path_length": "Path length (m)", "collisions": "Collisions", "steps": "Steps"}
    for key in SUMMARY_METRICS:
        lines.append(f"| {names[key]} | {format_stat(summary.stat(key))} |")
    lines.append("")
    if summary.outcomes is not None:
        lines += ["### How episodes ended (share of all episodes)", "", "| Outcome | Share |", "|---|---|"]
        lines += [f"| {OUTCOME_NAMES[name]} | {share:.{DIGITS}f} |" for name, share in summary.outcomes.items()]
        lines.append("")
    lines += _group_table("Per category", summary.per_category)
    lines += _group_table("Per house", summary.per_house)
    return "\n".join(lines).rstrip()


RUN_FILE = "run.json"  # an evaluation's identity: agent, split, profile, seed, checkpoint, config
EPISODES_FILE = "episodes.jsonl"  # its episode log


def evaluated_checkpoint(eval_dir: Path) -> Path | None:
    """The checkpoint an evaluation folder's ``run.json`` names (None: none, or no such file):
    which run a result came from, readable where the checkpoint itself is not."""
    try:
        checkpoint = json.loads((eval_dir / RUN_FILE).read_text()).get("checkpoint")
    except (OSError, ValueError, AttributeError):
        return None
    return Path(checkpoint) if isinstance(checkpoint, str) else None


def episode_records(summary_path: Path | str) -> dict[EpisodeKey, dict[str, Any]]:
    """The per-episode records beside a summary (its folder's ``episodes.jsonl``), by episode."""
    path = Path(summary_path)
    folder = path if path.is_dir() else path.parent
    return {record_key(r): r for r in EpisodeLog(folder / "episodes.jsonl").read()}


def paired_difference(a: Mapping[EpisodeKey, Mapping[str, Any]], b: Mapping[EpisodeKey, Mapping[str, Any]],
                      metric: str) -> MetricStat:
    """Mean [95% CI] of ``a - b`` per episode, over the episodes of ``a`` (paired trials: ``b``
    must hold every one of them)."""
    missing = [k for k in a if k not in b]
    if missing:
        raise EvalError(f"{len(missing)} episodes of one side are missing from the other, e.g. {missing[0]}")
    return metric_stat([float(a[k][metric]) - float(b[k][metric]) for k in a])


def compare_table(summary_paths: Iterable[Path | str], labels: Sequence[str] | None = None,
                  require_paired: bool = True, outcomes: bool = False, differences: bool = False,
                  categories: bool = False) -> str:
    """The README's baseline table: Method | Success | SPL | DTS, each mean [95% CI].

    With ``require_paired`` the summaries must come from the same episode plan (same
    split and digest): rows from different episodes are not comparable. ``outcomes`` adds
    the failure split (shares of all episodes; n/a for logs from before it was recorded).
    ``differences`` (paired rows only) adds a second table: the first row minus each other
    row, per episode, mean [95% CI]. ``categories`` adds a table of success per goal category
    (a column per row, the category's episode count in its own column).
    """
    paths = [Path(p) for p in summary_paths]
    if not paths:
        raise EvalError("compare_table needs at least one summary")
    docs = [load_summary(p) for p in paths]
    if labels is not None and len(labels) != len(docs):
        raise EvalError(f"got {len(labels)} labels for {len(docs)} summaries")
    if require_paired:
        first = (docs[0].split, docs[0].plan_digest)
        for p, d in zip(paths[1:], docs[1:]):
            if (d.split, d.plan_digest) != first:
                raise EvalError(f"{p}: not paired with {paths[0]} (split or episode list differ)")
    failures = [o.value for o in Outcome if o is not Outcome.SUCCESS] if outcomes else []
    head = "| Method | Success | SPL | DTS (m) |" + "".join(f" {FAILURE_COLUMNS[f]} |" for f in failures)
    rows = [head, "|---|---|---|---|" + "---|" * len(failures)]
    names = list(labels) if labels is not None else [d.agent for d in docs]
    for name, d in zip(names, docs):
        split = d.outcomes
        cells = "".join(f" {split[f]:.{DIGITS}f} |" if split else " n/a |" for f in failures)
        rows.append(f"| {name} | {format_stat(d.success)} | {format_stat(d.spl)} | {format_stat(d.dts)} |" + cells)
    if differences and len(docs) > 1:
        if not require_paired:
            raise EvalError("paired differences need paired summaries (drop --allow-unpaired)")
        records = [episode_records(p) for p in paths]
        rows += ["", f"Paired differences, {names[0]} minus each row, per episode (mean [95% CI]):", "",
                 f"| {names[0]} minus | Success | SPL | DTS (m) |", "|---|---|---|---|"]
        for name, other in zip(names[1:], records[1:]):
            rows.append(f"| {name} | " + " | ".join(format_stat(paired_difference(records[0], other, m))
                                                   for m in ("success", "spl", "dts")) + " |")
    if categories:
        rows += ["", *_category_table(docs, names)]
    return "\n".join(rows)


def _category_table(docs: Sequence[EvalSummary], names: Sequence[str]) -> list[str]:
    """Success per goal category, one column per summary (``n/a``: none of its episodes)."""
    cats = sorted({c for d in docs for c in d.per_category})
    lines = ["Success per goal category (mean [95% CI]):", "",
             "| Category | Episodes | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for c in cats:
        groups = [d.per_category.get(c) for d in docs]
        n = "/".join(str(k) for k in sorted({g.episodes for g in groups if g is not None}))
        lines.append(f"| {c} | {n} | " + " | ".join(format_stat(g.success) if g else "n/a" for g in groups) + " |")
    return lines
