"""A run's logs: ``metrics.csv`` (always) and TensorBoard (when the package is installed).

One CSV row per training round, with the fixed :data:`COLUMNS` (blank where a value does
not apply: DrQ's losses for PPO and the other way round, eval columns between
evaluations). ``frames`` is the x axis everywhere (TensorBoard's global step too).
Resuming from a checkpoint at F frames first drops the rows logged after it (rows with
frames > F, written before a crash overtook the next checkpoint), rewriting the file
atomically, and tells TensorBoard to purge its events past F: the resumed run then logs
those rounds again, once.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from objnav.errors import UserError
from objnav.fileio import append_bytes, atomic_write_text

METRICS_FILE = "metrics.csv"
TENSORBOARD_DIR = "tb"
COLUMNS = (
    "frames", "decisions", "episodes", "updates", "rounds", "wall_s", "paused_s", "frames_per_s",
    "train_success", "train_spl", "train_dts", "train_return",
    "critic_loss", "actor_loss", "alpha", "actor_entropy", "critic_q",
    "value_loss", "action_loss", "entropy", "approx_kl",
    "eval_success", "eval_spl", "eval_dts", "eval_episodes",
)
# Logs written before ``paused_s`` (the time the run was stopped, within ``wall_s``) read as
# logs of runs never stopped: their rows' paused_s is blank.
LEGACY_COLUMNS = tuple(c for c in COLUMNS if c != "paused_s")
COUNTER_COLUMNS = ("frames", "decisions", "episodes", "updates", "rounds", "eval_episodes")
PROGRESS_COLUMNS = ("decisions", "episodes", "updates", "rounds", "wall_s", "paused_s", "frames_per_s")
FLOAT_DIGITS = 6
TRAINING_QUARTERS = 4  # a run's training success is summarised per quarter of its frames
TB_NOTICE = "note: tensorboard is not installed (pip install tensorboard); logging to metrics.csv only"


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, int):
        return str(value)
    value = float(value)
    return "" if math.isnan(value) else f"{value:.{FLOAT_DIGITS}g}"


def _tb_group(column: str) -> str:
    """TensorBoard section of a column: progress, train, eval or learner."""
    if column in PROGRESS_COLUMNS:
        return "progress"
    if column.startswith(("train_", "eval_")):
        return column.split("_", 1)[0]
    return "learner"


def read_metrics(path: Path) -> list[dict[str, float | None]]:
    """Rows of a metrics.csv as numbers (None where blank); counters as ints. A log in the
    :data:`LEGACY_COLUMNS` reads with ``paused_s`` blank. A file that is no such log (not
    UTF-8, not CSV, other columns, a value that is no number) is a :class:`UserError` naming
    it and the line."""
    path = Path(path)
    if not path.is_file():
        return []
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise UserError(f"{path}: line {line} is not UTF-8 text (byte {data[err.start]:#04x}): not a metrics.csv "
                        "written by objnav", file=path) from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        if reader.fieldnames is None or tuple(reader.fieldnames) not in (COLUMNS, LEGACY_COLUMNS):
            raise UserError(f"{path}: header is not the expected columns {', '.join(COLUMNS)}", file=path)
        rows = []
        for line, raw in enumerate(reader, start=2):
            try:
                rows.append({k: (None if raw.get(k) in ("", None) else
                                 (int(raw[k]) if k in COUNTER_COLUMNS else float(raw[k])))
                             for k in COLUMNS})
            except (TypeError, ValueError) as err:
                raise UserError(f"{path}: line {line} is not a metrics row ({err})", file=path) from err
    except csv.Error as err:
        raise UserError(f"{path}: line {reader.reader.line_num} is not CSV ({err})", file=path) from None
    return rows


@dataclass(frozen=True)
class TrainingSummary:
    """A run's totals from its last metrics row, and its training success per quarter.

    ``wall_s`` counts the time the run was stopped (``paused_s``); its speed and the time it
    took (``running_s``) do not.

    ``success_by_quarter[q]``: the mean of ``train_success`` over the rounds that end in
    quarter ``q`` of the run's frames (None where no round of it logged one).
    """

    frames: int
    updates: int
    wall_s: float
    success_by_quarter: tuple[float | None, ...]
    paused_s: float = 0.0

    @property
    def running_s(self) -> float:
        return self.wall_s - self.paused_s

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.running_s if self.running_s > 0 else float("nan")


def summarize_training(rows: Sequence[Mapping[str, Any]], quarters: int = TRAINING_QUARTERS) -> TrainingSummary | None:
    """The :class:`TrainingSummary` of ``read_metrics`` rows (None for a run with no rows)."""
    if not rows:
        return None
    last = rows[-1]
    total = int(last["frames"])
    per: list[list[float]] = [[] for _ in range(quarters)]
    for row in rows:
        if row.get("train_success") is None or total <= 0:
            continue
        q = min(max(math.ceil(quarters * int(row["frames"]) / total) - 1, 0), quarters - 1)
        per[q].append(float(row["train_success"]))
    return TrainingSummary(frames=total, updates=int(last.get("updates") or 0), wall_s=float(last.get("wall_s") or 0.0),
                           success_by_quarter=tuple(sum(v) / len(v) if v else None for v in per),
                           paused_s=float(last.get("paused_s") or 0.0))


def read_training(run_dir: Path) -> TrainingSummary | None:
    """The :class:`TrainingSummary` of the run in ``run_dir`` (None before its first round):
    what ``--status`` shows of a run still training (a table reads its rows' copies instead)."""
    return summarize_training(read_metrics(run_dir / METRICS_FILE))


def _rows_text(rows: list[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_format(row.get(k)) for k in COLUMNS])
    return buf.getvalue()


class MetricsLog:
    """Appends rows to ``run_dir/metrics.csv`` and, when available, TensorBoard scalars."""

    def __init__(self, run_dir: Path, resume_frames: int | None = None, tensorboard: bool = True,
                 notice: Callable[[str], None] = print, rows: list[dict[str, Any]] | None = None) -> None:
        """``rows``: the file's rows when the caller read them already (``read_metrics``)."""
        self.path = Path(run_dir) / METRICS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume_frames is None:
            atomic_write_text(self.path, _rows_text([]))
        else:
            rows = read_metrics(self.path) if rows is None else rows
            kept = [r for r in rows if int(r["frames"] or 0) <= resume_frames]
            atomic_write_text(self.path, _rows_text(kept))
        self.writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                notice(TB_NOTICE)
            else:
                purge = None if resume_frames is None else resume_frames + 1
                self.writer = SummaryWriter(str(Path(run_dir) / TENSORBOARD_DIR), purge_step=purge)

    def append(self, row: Mapping[str, Any]) -> None:
        unknown = sorted(set(row) - set(COLUMNS))
        if unknown:
            raise KeyError(f"metrics row has unknown column(s) {unknown}")
        append_bytes(self.path, _rows_text([row]).split("\n", 1)[1].encode("utf-8"),
                     "the rows before it are kept; rerun (with --resume once the run has a last.pt)")
        if self.writer is not None:
            step = int(row["frames"])
            for key, value in row.items():
                if key != "frames" and value is not None and not (isinstance(value, float) and math.isnan(value)):
                    group = _tb_group(key)
                    self.writer.add_scalar(f"{group}/{key}", float(value), global_step=step)
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
