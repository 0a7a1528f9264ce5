"""Re-derive the failure split of finished evaluations from their own episode logs.

Until the step limit was taken into account (:func:`objnav.task.metrics.episode_outcome`),
an episode that ran out of steps was labelled a stop whenever its last action was STOP,
which the modular agents' is on their last step: timeouts counted as false-positive stops,
and no run showed a timeout while exploring. A record's outcome is a function of its own
fields (success, STOP, DTS, whether the target was in view, steps) and of the run's step
limit (``run.json``), so a finished folder is relabelled without running anything: every
line's ``outcome`` is rewritten, ``summary.json`` / ``summary.md`` are recomputed from the
log, and the summary keeps the command, commit and machine of the evaluation, adding
``relabelled`` (the command and commit that rewrote the labels). Every other number of the
summary must come out as it was, or nothing is written. An evaluation resumed on an
old log re-derives its lines the same way before it appends (:func:`relabel_log`), so its
log and summary follow one rule.

    objnav relabel results/baselines/frontier results/paper/evals/drq-240159f
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from objnav.eval.plan import EvalError
from objnav.eval.provenance import git_commit
from objnav.eval.results import (EPISODES_FILE, RUN_FILE, SUMMARY_FILE, EpisodeLog, record_key, record_line,
                                 summarize_records, write_summary)
from objnav.eval.summary import Relabelling, load_summary
from objnav.fileio import atomic_write_bytes
from objnav.task.metrics import episode_outcome

# Keys of summary.json the relabelling recomputes and must find unchanged (all but outcomes).
KEPT_STATS = ("episodes", "success", "spl", "softspl", "dts", "path_length", "collisions", "steps",
              "per_category", "per_house", "episode_seconds")


@dataclass(frozen=True)
class Relabelled:
    """What relabelling one folder changed: episodes whose outcome changed, and the shares."""

    folder: Path
    changed: int
    episodes: int
    before: Mapping[str, float]
    after: Mapping[str, float]


def step_limit(folder: Path) -> int:
    """The run's step limit, from its ``run.json`` (``config.task.max_episode_steps``)."""
    path = folder / RUN_FILE
    try:
        limit = json.loads(path.read_text())["config"]["task"]["max_episode_steps"]
    except OSError as exc:
        raise EvalError(f"{path}: cannot read it ({exc.strerror}); is {folder} an evaluation folder?") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise EvalError(f"{path}: no field 'config.task.max_episode_steps'") from exc
    if not isinstance(limit, int) or limit <= 0:
        raise EvalError(f"{path}: field 'config.task.max_episode_steps' must be a positive integer, got {limit!r}")
    return limit


def outcome_of(record: dict[str, Any], max_steps: int) -> str:
    """A log line's outcome from its own fields and the run's step limit."""
    return episode_outcome(bool(record["success"]), bool(record["stop_called"]), float(record["dts"]),
                           bool(record["target_seen"]), int(record["steps"]) >= max_steps).value


def relabelled_records(records: list[dict[str, Any]], max_steps: int) -> tuple[list[dict[str, Any]], int]:
    """The records with their outcomes re-derived (those without ``target_seen`` kept as they are),
    and how many outcomes changed."""
    new = [{**r, "outcome": outcome_of(r, max_steps)} if "target_seen" in r else r for r in records]
    return new, sum(a.get("outcome") != b.get("outcome") for a, b in zip(records, new))


def write_log(path: Path, records: list[dict[str, Any]]) -> None:
    """Replace an episode log by ``records``, atomically."""
    atomic_write_bytes(path, b"".join(record_line(r) for r in records))


def relabel_log(log: EpisodeLog, max_steps: int) -> int:
    """Rewrite a log's stale outcomes in place (atomically) before a run appends to it, so a
    resumed evaluation's lines and its summary follow one rule; returns how many changed.
    A truncated last line is cut off first, as the run's own read would."""
    new, changed = relabelled_records(log.read(repair=True), max_steps)
    if changed:
        write_log(log.path, new)
    return changed


def relabel(folder: Path | str, command: str) -> Relabelled:
    """Relabel one finished evaluation folder in place (module docstring)."""
    folder = Path(folder)
    max_steps = step_limit(folder)
    summary_path = folder / SUMMARY_FILE
    if not summary_path.is_file():
        raise EvalError(f"{summary_path}: no summary: finish the evaluation first (rerun its command)")
    summary = load_summary(summary_path)
    records = EpisodeLog(folder / EPISODES_FILE).read()
    if len(records) != summary.episodes:
        raise EvalError(f"{folder / EPISODES_FILE}: {len(records)} episodes, but {summary_path} summarises "
                        f"{summary.episodes}; finish or re-run the evaluation")
    lacking = [r["episode_id"] for r in records if "target_seen" not in r]
    if lacking:
        raise EvalError(f"{folder / EPISODES_FILE}: episode '{lacking[0]}' has no field 'target_seen' (a log from "
                        "before the failure split): re-run the evaluation to get its outcomes")
    new, changed = relabelled_records(records, max_steps)
    # The plan's order (houses, then episodes, as the harness orders its summary): the bootstrap
    # intervals depend on it, so every other number must come out as the evaluation wrote it.
    stats = summarize_records(sorted(new, key=record_key))
    moved = [k for k in KEPT_STATS if getattr(stats, k) != getattr(summary, k)]
    if moved:
        raise EvalError(f"{summary_path}: field '{moved[0]}' does not come out of {EPISODES_FILE} as recorded; "
                        "the log and the summary disagree: re-run the evaluation")
    after = stats.outcomes or {}  # every record has an outcome here (target_seen checked above)
    before = dict(summary.outcomes or {})
    if changed or stats.outcomes != summary.outcomes:
        write_log(folder / EPISODES_FILE, new)
        write_summary(folder, dataclasses.replace(summary, outcomes=stats.outcomes,
                                                  relabelled=Relabelling(command, **git_commit())))
    return Relabelled(folder, changed, len(new), before, after)


def describe(result: Relabelled) -> str:
    """One line per folder: how many outcomes changed, and the shares that moved (before -> after)."""
    moved = [f"{k} {result.before.get(k, 0.0):.3f} -> {share:.3f}" for k, share in result.after.items()
             if result.before.get(k) != share]
    return (f"{result.folder}: {result.changed} of {result.episodes} outcomes changed; "
            + (", ".join(moved) if moved else "no share changed"))
