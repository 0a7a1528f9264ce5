"""Where a table stands: each row's training frames and evaluated episodes, running nothing.

Tables II and III are eight training runs and eight evaluations; on a 2-core machine they
take days and several sittings. :func:`table_status` reads what the runner would resume
from (each run's ``last.pt``, each evaluation's ``episodes.jsonl`` and ``summary.json``) so
one command says what is done, what is half-way and what has not started, and whether a
process works on a row now (its folder's lock is held); it never starts or locks anything.
:func:`write_so_far` writes the table of the rows that are done, as they land.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

from objnav.errors import UserError
from objnav.eval.backend import DEFAULT_EVAL_WORKERS
from objnav.eval.plan import episode_key, select_episodes
from objnav.eval.results import EpisodeLog, record_key
from objnav.fileio import lock_holder
from objnav.experiments.runner import (DEFAULT_EPISODES_PER_SCENE, DEFAULT_RUNS, ExperimentError, PartResult,
                                       check_experiment, eval_folder, experiment_identity, finished_evaluation,
                                       kept_policy_frames, part_config, run_budget, run_folder, table_spec,
                                       trained_frames, training_copy)
from objnav.experiments.specs import Part
from objnav.task.dataset import DEFAULT_ROOT, SplitSpec, load_split
from objnav.train.metrics_log import TrainingSummary, read_training

SUMMARY_FILE = "summary.json"


@dataclasses.dataclass(frozen=True)
class PartStatus:
    """One row's progress; ``frames``/``budget`` are None for a row that does not train."""

    part: Part
    run_dir: Path | None
    frames: int | None  # frames in the run's last.pt or kept policy (None: not started, or nothing to train)
    budget: int | None  # frames the run trains to
    eval_dir: Path | None  # None until its training is done (the folder is named by its frames)
    episodes: int  # planned episodes evaluated so far
    planned: int | None  # None when the split is not built here
    finished: bool  # the evaluation's summary is written
    running: bool = False  # a process holds the run's or the evaluation's folder now
    # The run's metrics.csv, which runs ahead of last.pt (checkpoints come every 20k frames):
    # frames logged so far (a run in training) and the run's frames/s over its wall time
    # (any run whose log is in its folder or copied beside the tables).
    logged_frames: int | None = None
    frames_per_s: float | None = None
    # The evaluation's episodes so far: their mean wall seconds, each in its own worker.
    episode_s: float | None = None
    # One worker's seconds for the planned episodes still to evaluate, from the same episodes'
    # times in finished evaluations of its kind, scaled by this row's pace on the episodes both
    # have (None: no such evaluation; the mean so far is used). Episodes differ by house and
    # the plan runs the houses in order, so the mean so far misjudges what is left.
    left_s: float | None = None

    @property
    def train_kind(self) -> tuple[str, int | None]:
        """Rows whose runs cost alike per frame: the agent trained and the frames per run."""
        return self.part.agent, self.budget

    @property
    def eval_kind(self) -> tuple[str, tuple[str, ...]]:
        """Rows whose evaluations cost alike per episode: the agent and its evaluation overrides."""
        return self.part.agent, self.part.eval_overrides

    @property
    def untrained(self) -> bool:
        """A row that trains whose run has not reached its budget yet."""
        return self.budget is not None and (self.frames or 0) < self.budget

    @property
    def state(self) -> str:
        if self.finished:
            return "done"
        if self.untrained:
            return "not started" if self.frames is None and not self.running else "training"
        return "evaluating" if self.episodes or self.running else "evaluation not started"

    def logged_progress(self, time_left: bool = True) -> str:
        """What the metrics log adds to the checkpoint's count for a run in training (else ""):
        frames logged past ``last.pt`` and, with ``time_left`` while a process trains it, the
        time left at the run's rate, e.g. ``52300 logged, about 25 min left at 45 frames/s``."""
        logged, rate, budget = self.logged_frames, self.frames_per_s, self.budget
        if logged is None or budget is None or logged <= (self.frames or 0) or (self.frames or 0) >= budget:
            return ""
        text = f"{logged} logged"
        if time_left and self.running and rate is not None and rate > 0:
            text += f", about {max(budget - logged, 0) / rate / 60:.0f} min left at {rate:.0f} frames/s"
        return text

    def evaluation_left(self, workers: int) -> str:
        """The time left of an evaluation a process runs now, at its episodes' mean so far
        with ``workers`` in parallel (else ""), e.g. ``about 14 min left with 2 workers``."""
        if self.state != "evaluating" or not self.running or self.episode_s is None or self.planned is None:
            return ""
        left = self.worker_seconds_left() / max(workers, 1)
        return f"about {left / 60:.0f} min left with {workers} worker{'' if workers == 1 else 's'}"

    def worker_seconds_left(self, per_episode: float | None = None) -> float:
        """One worker's seconds for the episodes left: :attr:`left_s`, else each at
        ``per_episode`` (default: this row's mean so far)."""
        if self.left_s is not None:
            return self.left_s
        per_episode = self.episode_s if per_episode is None else per_episode
        return max((self.planned or 0) - self.episodes, 0) * (per_episode or 0.0)

    def describe(self) -> str:
        """The state with its counts, e.g. ``training, 80060 / 120000 frames; 90300 logged``
        (no time left: the ``--so-far`` banner that shows it is kept)."""
        state = self.state
        if state == "training":
            ahead = self.logged_progress(time_left=False)
            return f"training, {self.frames or 0} / {self.budget} frames" + (f"; {ahead}" if ahead else "")
        if state == "evaluating":
            return f"evaluating, {self.episodes} / {'?' if self.planned is None else self.planned} episodes"
        return state


def _rate_of_kind(rows: Sequence[PartStatus], value: Callable[[PartStatus], float | None],
                  kind: Callable[[PartStatus], object]) -> dict[object, float]:
    """Per kind, the figure a row without its own goes by: the mean over the rows of that kind
    running now (this machine, today) if any has one, else over all that have one."""
    out: dict[object, float] = {}
    for k in {kind(r) for r in rows}:
        same = [r for r in rows if kind(r) == k and value(r) is not None]
        now = [r for r in same if r.running] or same
        if now:
            out[k] = sum(value(r) or 0.0 for r in now) / len(now)
    return out


def work_left(rows: Sequence[PartStatus], workers: int = DEFAULT_EVAL_WORKERS) -> tuple[float, list[str]]:
    """Seconds of machine time the unfinished rows still need, one part at a time, and the
    rows it cannot time (no row of their kind has a rate yet).

    A run's frames left go at its own frames/s so far, else at its kind's
    (:func:`_rate_of_kind`: same agent and budget); an evaluation's episodes left at their
    times in finished evaluations of its kind (:attr:`PartStatus.left_s`), else at its own
    mean episode time, else its kind's (same agent and evaluation overrides), ``workers``
    at a time. A plan of days says how many, before its first sitting ends."""
    rates = _rate_of_kind(rows, lambda r: r.frames_per_s, lambda r: r.train_kind)
    episode_s = _rate_of_kind(rows, lambda r: r.episode_s if r.episodes else None, lambda r: r.eval_kind)
    seconds, untimed = 0.0, []
    counted: set[Path] = set()  # runs already timed: two rows may evaluate one run (Table I's drq_gt)
    for r in rows:
        if r.finished:
            continue
        rate = r.frames_per_s if r.frames_per_s else rates.get(r.train_kind)
        per_episode = r.episode_s if r.episodes and r.episode_s else episode_s.get(r.eval_kind)
        frames_left = 0 if r.budget is None else max(r.budget - max(r.frames or 0, r.logged_frames or 0), 0)
        if r.run_dir is not None:
            frames_left = 0 if r.run_dir in counted else frames_left
            counted.add(r.run_dir)
        if (frames_left and not rate) or per_episode is None or r.planned is None:
            untimed.append(r.part.name)
            continue
        seconds += frames_left / rate if frames_left and rate else 0.0
        seconds += r.worker_seconds_left(per_episode) / max(workers, 1)
    return seconds, untimed


def _planned_keys(root: Path, split: str | SplitSpec, episodes_per_scene: int) -> set[tuple[str, str]] | None:
    try:
        return {episode_key(ep) for ep in select_episodes(load_split(root, split), episodes_per_scene)}
    except (UserError, OSError):
        return None  # the split is not built (or not readable) here: episodes are still counted


def _evaluated(eval_dir: Path, planned: set[tuple[str, str]] | None) -> dict[tuple[str, str], float]:
    """Wall seconds of each planned episode evaluated so far (the first record of each)."""
    seconds: dict[tuple[str, str], float] = {}
    for r in EpisodeLog(eval_dir / "episodes.jsonl").read():
        key = record_key(r)
        if (planned is None or key in planned) and key not in seconds:
            seconds[key] = float(r["seconds"])
    return seconds


def _seconds_left(own: dict[tuple[str, str], float], peers: Sequence[dict[tuple[str, str], float]],
                  planned: set[tuple[str, str]] | None) -> float | None:
    """One worker's seconds for ``planned`` episodes not in ``own``: each at its mean over the
    finished ``peers`` (same kind), times ``own``'s pace against them on the episodes both ran;
    an episode no peer has goes at ``own``'s mean. None without peers, a plan or an episode of its own."""
    if not peers or planned is None or not own:
        return None
    mean = {k: sum(p[k] for p in peers if k in p) / n for k in planned if (n := sum(k in p for p in peers))}
    peer_time = sum(mean[k] for k in own if k in mean)
    pace = sum(own[k] for k in own if k in mean) / peer_time if peer_time > 0 else 1.0
    own_mean = sum(own.values()) / len(own)
    return sum(pace * mean[k] if k in mean else own_mean for k in planned if k not in own)


def table_status(
    table: str,
    profile: str = "cpu",
    out: Path | str = "results/paper",
    *,
    runs_dir: Path | str = DEFAULT_RUNS,
    parts: Sequence[str] | None = None,
    frames: int | None = None,
    episodes_per_scene: int | None = None,
    overrides: Sequence[str] = (),
    root: Path | str = DEFAULT_ROOT,
    eval_split: str | SplitSpec | None = None,
) -> list[PartStatus]:
    """Every row of ``table`` (or those named in ``parts``) with what
    :func:`~objnav.experiments.run_table`, given the same arguments, would find done."""
    spec = table_spec(table, parts)
    out, runs_dir, root = Path(out), Path(runs_dir), Path(root)
    per_scene = DEFAULT_EPISODES_PER_SCENE if episodes_per_scene is None else episodes_per_scene
    planned = _planned_keys(root, eval_split or "val", per_scene)
    budget, _, own_budget = run_budget(spec, profile, overrides, frames)
    rows = []
    # A run evaluated by two rows (Table I's drq_gt) is read once: its checkpoint's frames and,
    # while it trains, its metrics log.
    run_progress: dict[Path, tuple[int | None, TrainingSummary | None, float | None]] = {}
    seconds: dict[str, dict[tuple[str, str], float]] = {}  # each row's evaluated episodes' wall seconds
    for part in [p for p in spec.parts if not parts or p.name in parts]:
        run_dir = done = target = logged = rate = None
        eval_dir: Path | None = eval_folder(out, part, None)
        if part.trained:
            trainer = spec.trainer(part)
            run_dir = runs_dir / profile / run_folder(spec, part, budget, own_budget)
            train_cfg = part_config(profile, trainer, overrides, budget)
            target = train_cfg.train.total_frames
            if run_dir not in run_progress:
                ckpt_frames = trained_frames(run_dir)
                if ckpt_frames is None:  # as the runner does: a row evaluated in the results is done,
                    # and one whose acting weights are kept beside them is trained
                    ckpt_frames = (finished_evaluation(out, part, run_dir, target)
                                   or kept_policy_frames(out, trainer, train_cfg, run_dir))
                trained = ckpt_frames is not None and ckpt_frames >= target
                # the whole run's frames/s: what its kind's rows still to train go by
                whole = read_training(run_dir) or read_training(training_copy(out, run_dir))
                run_progress[run_dir] = (ckpt_frames, None if trained else whole,
                                         None if whole is None else whole.frames_per_s)
            done, logged, rate = run_progress[run_dir]
            eval_dir = eval_folder(out, part, done) if done is not None and done >= target else None
        seconds[part.name] = {} if eval_dir is None else _evaluated(eval_dir, planned)
        times = seconds[part.name]
        finished = eval_dir is not None and (eval_dir / SUMMARY_FILE).is_file()
        running = any(d is not None and lock_holder(d) is not None for d in (run_dir, eval_dir))
        rows.append(PartStatus(part, run_dir, done, target, eval_dir, len(times),
                               None if planned is None else len(planned), finished, running,
                               None if logged is None else logged.frames, rate,
                               sum(times.values()) / len(times) if times else None))
    return [r if r.finished or not r.episodes else dataclasses.replace(r, left_s=_seconds_left(
        seconds[r.part.name], [seconds[o.part.name] for o in rows if o.finished and o.eval_kind == r.eval_kind],
        planned)) for r in rows]


def first_untrained(rows: Sequence[PartStatus], agents: Sequence[str]) -> str | None:
    """The first row, taking ``agents`` in their order and each agent's rows in the table's,
    whose run is not trained to its budget (None: all are). A sitting that may end before a
    long run does starts it first: the seeds plan passes ("drq", "semexp"), DrQ's run being
    the longer, and a run stopped by a machine's end starts again where runs/ is gone."""
    for agent in agents:
        for r in rows:
            if r.part.agent == agent and r.untrained:
                return r.part.name
    return None


def status_markdown(rows: Sequence[PartStatus], workers: int = DEFAULT_EVAL_WORKERS) -> str:
    """The rows as a Markdown table: row, training frames, evaluated episodes, state; a row
    in evaluation now says its time left with ``workers`` (the run's ``--workers``)."""
    lines = ["| Row | Training (frames) | Evaluation (episodes) | State |", "|---|---:|---:|---|"]
    for r in rows:
        training = "-" if r.budget is None else f"{r.frames or 0} / {r.budget}"
        ahead = r.logged_progress()
        if not ahead and r.budget is not None and (r.frames or 0) >= r.budget and r.frames_per_s:
            # a trained run's speed over its wall time: machines differ 2x, so the rate of the
            # run training now reads against these
            ahead = f"at {r.frames_per_s:.0f} frames/s"
        training += f" ({ahead})" if ahead else ""
        planned = "?" if r.planned is None else str(r.planned)
        left = r.evaluation_left(workers)
        planned += f" ({left})" if left else ""
        now = ", running now" if r.running else ""
        lines.append(f"| {r.part.label} (`{r.part.name}`) | {training} | {r.episodes} / {planned} | {r.state}{now} |")
    done = sum(r.finished for r in rows)
    lines.append("")
    lines.append(f"{done} of {len(rows)} rows done.")
    if done < len(rows):
        seconds, untimed = work_left(rows, workers)
        if any(r.planned is None for r in rows):
            # a new machine before its first training has built the data: the episodes an
            # evaluation plays are not known here, so no evaluation can be timed
            lines.append("The val episodes are not built here, so no evaluation's episodes can be counted "
                         "(`objnav data build` builds them; a training builds them first).")
        unfinished = [r for r in rows if not r.finished]
        if len(untimed) == len(unfinished):
            text = "Left: not known yet (no row left has a rate of its kind or a count of its episodes)"
        else:
            text = (f"Left: about {seconds / 3600:.1f} h of this machine, one part at a time with {workers} evaluation "
                    "worker" + ("" if workers == 1 else "s") + " (each row at its own rate so far, else at its kind's; "
                    "an evaluation's episodes left at their times in finished ones of its kind, at its pace)")
            if untimed:
                text += f"; not counted, no rate of their kind or no count of its episodes yet: {', '.join(untimed)}"
        lines.append(text + ".")
    return "\n".join(lines)


def write_so_far(
    table: str,
    profile: str = "cpu",
    out: Path | str = "results/paper",
    *,
    runs_dir: Path | str = DEFAULT_RUNS,
    frames: int | None = None,
    episodes_per_scene: int | None = None,
    overrides: Sequence[str] = (),
    root: Path | str = DEFAULT_ROOT,
    eval_split: str | SplitSpec | None = None,
    command: str = "",
) -> Path:
    """Write ``table`` from the rows that are done, naming the rest; trains and evaluates nothing.

    A table of Tables II and III's size takes several sittings; this puts the finished rows
    in the table's own layout (intervals, differences, charts) as each one lands, with a
    banner saying which rows are still to come. Returns the written ``.md``.
    """
    from objnav.experiments.report import write_report

    spec = table_spec(table)
    out = Path(out)
    per_scene = DEFAULT_EPISODES_PER_SCENE if episodes_per_scene is None else episodes_per_scene
    rows = table_status(table, profile, out, runs_dir=runs_dir, frames=frames, episodes_per_scene=per_scene,
                        overrides=overrides, root=root, eval_split=eval_split)
    done = [r for r in rows if r.finished]
    if not done:
        raise ExperimentError(f"{table}: no row is done yet in {out} (`objnav experiment {table} --status` "
                              "says where each stands)")
    check_experiment(out, experiment_identity(profile, frames, overrides, eval_split))
    results = [PartResult(r.part, r.eval_dir / SUMMARY_FILE, r.run_dir, r.frames,
                          None if r.run_dir is None else training_copy(out, r.run_dir)) for r in done]
    pending = [(r.part.label, r.describe()) for r in rows if not r.finished]
    budget, full, _ = run_budget(spec, profile, overrides, frames)
    return write_report(spec, results, out, profile=profile, command=command, episodes_per_scene=per_scene,
                        frames_per_run=full if budget is None else budget, pending=pending)
