"""Run one of the paper's tables: train what is missing, evaluate every row, write the table.

Folders: each learned part trains in ``<runs>/<profile>/<name>`` (checkpoints, replay, the
run's own periodic evaluations; ``<name>-<frames>f`` for a run at Tables II and III's own
budget, ``experiment.ablation_frames``); every row is evaluated into
``<out>/evals/<name>[-<frames>f]`` on the same val episodes (paired trials), and the table
files go to ``<out>``. A finished run's small files go to ``<out>/training/<run folder>`` and
its evaluation to ``<out>/evals`` as soon as each is done, before the next part starts; its
acting weights go there too (``policy.pt``, :func:`objnav.checkpoints.export_policy`), and
the row is evaluated from them, so a machine without the run's ``last.pt`` (65 MB, not kept
with the results) continues the evaluation instead of training the run again. Everything
resumes: a finished run is not trained again, a stopped one continues from its ``last.pt``,
an evaluation continues its ``episodes.jsonl``. Parts
can run in parallel, one process each (``parts=["semexp"]``); the lock every training run and
evaluation holds on its folder (:func:`objnav.fileio.folder_lock`) keeps two processes from
writing the same one, and the table is written once every part is done.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from objnav.checkpoints import TrainingCheckpoint
from objnav.errors import UserError
from objnav.eval.backend import DEFAULT_EVAL_WORKERS, LOCAL, Backend
from objnav.eval.results import evaluated_checkpoint
from objnav.experiments.specs import TABLES, Budget, Part, TableSpec
from objnav.config import with_changes
from objnav.fileio import atomic_write_bytes, atomic_write_text
from objnav.task.dataset import DEFAULT_ROOT, SplitSpec
from objnav.train.config import Config, load_config

DEFAULT_RUNS = Path("runs/experiments")
EVALS_DIR = "evals"
RUNS_COPY_DIR = "training"  # small files of each training run, copied beside the table
COPIED_RUN_FILES = ("config.yaml", "metrics.csv", "learning_curve.png")
POLICY_FILE = "policy.pt"  # the run's acting weights, beside its small files: what its rows are evaluated with
EXPERIMENT_FILE = "experiment.json"
# Val episodes per house for the tables: the paper's 200 per house, its 1000 episodes
# (SPEC section 4), at both profiles (about 12 min per row with 2 workers on 2 cores).
DEFAULT_EPISODES_PER_SCENE = 200


class ExperimentError(UserError, ValueError):
    """Bad experiment input, or a run/evaluation folder that another process holds."""


@dataclasses.dataclass
class PartResult:
    """Where one row's numbers come from."""

    part: Part
    summary_path: Path
    run_dir: Path | None = None  # the training run (learned parts)
    frames: int | None = None
    # The run's small files (metrics.csv) as copied beside the table: the report reads them
    # there, so a finished table is rebuilt from the results alone, checkpoints gone or not.
    training_files: Path | None = None


def part_config(profile: str, part: Part, overrides: Sequence[str], frames: int | None,
                evaluation: bool = False) -> Config:
    """The profile with the part's overrides, then the caller's, then the frame budget; for
    ``evaluation`` the part's evaluation-only overrides last (they win over the caller's)."""
    extra = list(part.eval_overrides) if evaluation else []
    cfg = load_config(profile, None, [*part.overrides, *overrides, *extra])
    return with_changes(cfg, "train", {} if frames is None else {"total_frames": frames}, f"--frames {frames}")


def table_frames(spec: TableSpec, profile: str, overrides: Sequence[str], frames: int | None) -> int | None:
    """Frames per run of ``spec``: ``--frames``, else the profile's budget for the table
    (Tables II and III: ``experiment.ablation_frames``); None: ``train.total_frames``."""
    if frames is not None or spec.budget is Budget.FULL:
        return frames
    return load_config(profile, None, list(overrides)).experiment.ablation_frames


def table_spec(table: str, parts: Sequence[str] | None = None) -> TableSpec:
    """The table's spec; an unknown table or part name is an :class:`ExperimentError`."""
    if table not in TABLES:
        raise ExperimentError(f"unknown table '{table}' (choose one of {', '.join(TABLES)})")
    spec = TABLES[table]
    names = [p.name for p in spec.parts]
    unknown = [p for p in parts or () if p not in names]
    if unknown:
        raise ExperimentError(f"{table} has no part {', '.join(unknown)} (its parts: {', '.join(names)})")
    return spec


def eval_folder(out: Path, part: Part, frames: int | None) -> Path:
    """Where a row is evaluated: ``<out>/evals/<part>``, ``-<frames>f`` for a trained row."""
    return out / EVALS_DIR / (part.name if frames is None else f"{part.name}-{frames}f")


def run_budget(spec: TableSpec, profile: str, overrides: Sequence[str],
               frames: int | None) -> tuple[int | None, int, bool]:
    """(frames per run or None, Table I's ``train.total_frames``, whether the runs live in
    folders of their own): runs at the ablation budget live apart from Table I's, unless
    the two budgets agree."""
    budget = table_frames(spec, profile, overrides, frames)
    full = load_config(profile, None, list(overrides)).train.total_frames
    return budget, full, frames is None and budget is not None and budget != full


def run_folder(spec: TableSpec, part: Part, frames: int | None, own_budget: bool) -> str:
    """The training folder's name: the run's part, with ``-<frames>f`` at the ablation budget."""
    name = spec.trainer(part).name
    return f"{name}-{frames}f" if own_budget and frames is not None else name


def _last_checkpoint(run_dir: Path) -> TrainingCheckpoint | None:
    from objnav.checkpoints import read_checkpoint
    from objnav.train.checkpoint import LAST_CHECKPOINT

    path = run_dir / LAST_CHECKPOINT
    return read_checkpoint(path) if path.is_file() else None


def training_copy(out: Path, run_dir: Path) -> Path:
    """Where a run's small files are copied beside the tables: ``<out>/training/<run>``."""
    return out / RUNS_COPY_DIR / run_dir.name


def finished_evaluation(out: Path, part: Part, run_dir: Path, budget: int) -> int | None:
    """Frames of the row's finished evaluation in ``out`` (its ``summary.json`` written) of
    the checkpoint of ``run_dir``'s run (by profile and run folder, as its ``run.json``
    names it, wherever the runs folder was) at ``budget`` frames or more; the latest if
    several, None if none. Such a row is done: its table is rebuilt on a machine that never
    held the checkpoint."""
    pattern = re.compile(rf"{re.escape(part.name)}-(\d+)f")
    found = []
    for d in (out / EVALS_DIR).glob(f"{part.name}-*f"):
        m = pattern.fullmatch(d.name)
        checkpoint = evaluated_checkpoint(d)
        if (m and int(m.group(1)) >= budget and (d / "summary.json").is_file() and checkpoint is not None
                and checkpoint.parent.parts[-2:] in (run_dir.parts[-2:], training_copy(out, run_dir).parts[-2:])):
            found.append(int(m.group(1)))
    return max(found) if found else None


def trained_frames(run_dir: Path) -> int | None:
    """Frames of the run's ``last.pt`` (None when it has none)."""
    ckpt = _last_checkpoint(run_dir)
    return None if ckpt is None else ckpt.frames


def kept_policy_frames(out: Path, part: Part, cfg: Config, run_dir: Path) -> int | None:
    """Frames of the run's acting weights kept beside the tables (None: none kept); refused
    when they were trained with another config than the part asks for."""
    from objnav.checkpoints import read_policy
    from objnav.config import to_dict
    from objnav.train.api import config_differences, resolve_config

    path = training_copy(out, run_dir) / POLICY_FILE
    if not path.is_file():
        return None
    policy = read_policy(path)
    diff = config_differences(policy.config, to_dict(resolve_config(cfg, part.agent)))
    if diff:
        raise ExperimentError(f"{path} was trained with another config than part '{part.name}' asks for "
                              f"({'; '.join(diff[:5])})", file=path)
    return policy.frames


def _keep_policy(run_dir: Path, dest: Path, frames: int) -> Path:
    """The run's acting weights at ``frames`` in ``dest`` (exported unless already there)."""
    from objnav.checkpoints import export_policy, read_policy
    from objnav.train.checkpoint import LAST_CHECKPOINT

    path = dest / POLICY_FILE
    if not path.is_file() or read_policy(path).frames != frames:
        export_policy(run_dir / LAST_CHECKPOINT, path)
    return path


def _evaluation_checkpoint(eval_dir: Path, policy: Path) -> Path:
    """``policy``, unless the row's evaluation began with another file that is still there (a
    row evaluated from the run's ``last.pt`` before policies were kept, whose ``run.json``
    names that file by its path alone): it continues with that file."""
    began = evaluated_checkpoint(eval_dir)
    return began if began is not None and began.is_file() else policy


def ensure_trained(part: Part, cfg: Config, run_dir: Path, *, root: Path, train_split: str | SplitSpec | None,
                   eval_split: str | SplitSpec | None, progress: bool, notice: Callable[[str], None],
                   backend: Backend = LOCAL) -> int:
    """Train ``part`` into ``run_dir`` unless its budget is already spent; returns its frames."""
    from objnav.config import to_dict
    from objnav.train.api import config_differences, resolve_config, train
    from objnav.train.checkpoint import LAST_CHECKPOINT

    ckpt = _last_checkpoint(run_dir)
    done = None if ckpt is None else ckpt.frames
    if ckpt is not None and ckpt.frames >= cfg.train.total_frames:
        diff = config_differences(ckpt.config, to_dict(resolve_config(cfg, part.agent)))
        if diff:
            raise ExperimentError(f"{run_dir / LAST_CHECKPOINT} was trained with another config than "
                                  f"part '{part.name}' asks for ({'; '.join(diff[:5])})")
        notice(f"{part.name}: trained ({done} frames in {run_dir})")
        return done
    del ckpt  # train() reads it again to resume; do not hold two copies
    notice(f"{part.name}: {'resuming' if done is not None else 'training'} {part.agent} in {run_dir} "
           f"to {cfg.train.total_frames} frames")
    # train() holds run_dir's lock: a second process on the same part is refused with our pid.
    result = train(part.agent, cfg, run_dir, root=root, resume=done is not None, train_split=train_split,
                   eval_split=eval_split, progress=progress, notice=notice, backend=backend)
    return result.frames


def _copy_run_files(run_dir: Path, dest: Path) -> None:
    for name in COPIED_RUN_FILES:
        src = run_dir / name
        if src.is_file():
            atomic_write_bytes(dest / name, src.read_bytes())


def experiment_identity(profile: str, frames: int | None, overrides: Sequence[str],
                        eval_split: str | SplitSpec | None) -> dict[str, Any]:
    """What an ``--out`` folder's results were made with (``experiment.json``)."""
    return {"profile": profile, "frames": frames, "overrides": list(overrides),
            "eval_split": getattr(eval_split, "name", eval_split) or "val"}


def check_experiment(out: Path, identity: dict[str, Any]) -> None:
    """Refuse an ``--out`` that holds an experiment of another profile or setting."""
    path = out / EXPERIMENT_FILE
    if path.is_file():
        try:
            held = json.loads(path.read_text())
        except ValueError as err:
            raise ExperimentError(f"{path}: not valid JSON ({err}); fix or delete it", file=path) from err
        if not isinstance(held, dict):
            raise ExperimentError(f"{path}: top level must be an object; fix or delete it", file=path)
        diff = [k for k in identity if held.get(k) != identity[k]]
        if diff:
            raise ExperimentError(f"{path}: {out} holds results of another setting "
                                  f"({', '.join(f'{k}: {held.get(k)!r} vs {identity[k]!r}' for k in diff)}); "
                                  "choose another --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(identity, indent=1) + "\n")


def run_part(spec: TableSpec, part: Part, profile: str, out: Path, *, runs_dir: Path, frames: int | None,
             own_budget: bool, episodes_per_scene: int | None, workers: int, overrides: Sequence[str], root: Path,
             train_split: str | SplitSpec | None, eval_split: str | SplitSpec | None, progress: bool,
             command: str, notice: Callable[[str], None], backend: Backend = LOCAL) -> PartResult:
    """Train (if learned) and evaluate one part; returns where its summary lies.

    A learned part trains with its run's config and is evaluated with the same config plus
    its evaluation-only overrides: perception, the cadence and the rest are the profile's
    (and the caller's) in both, never fixed here.
    """
    from objnav.eval.harness import evaluate

    cfg = part_config(profile, part, overrides, frames, evaluation=True)
    split = eval_split or cfg.train.eval_split
    if not part.trained:
        eval_dir = eval_folder(out, part, None)
        notice(f"{part.name}: evaluating on {getattr(split, 'name', split)}")
        evaluate(part.agent, cfg, split, episodes_per_scene, workers, eval_dir, root=root, progress=progress,
                 command=command, backend=backend)
        return PartResult(part, eval_dir / "summary.json")
    trainer = spec.trainer(part)
    run_dir = runs_dir / profile / run_folder(spec, part, frames, own_budget)
    copy = training_copy(out, run_dir)
    train_cfg = part_config(profile, trainer, overrides, frames)
    budget = train_cfg.train.total_frames
    evaluated = finished_evaluation(out, part, run_dir, budget)
    in_runs = trained_frames(run_dir)  # reads last.pt (65 MB): once
    if evaluated is not None and in_runs is None:
        eval_dir = eval_folder(out, part, evaluated)
        notice(f"{part.name}: done in {eval_dir} (its run's checkpoint is not in {run_dir}; nothing to train)")
        return PartResult(part, eval_dir / "summary.json", run_dir, evaluated, copy)
    kept = kept_policy_frames(out, trainer, train_cfg, run_dir) if in_runs is None else None
    if kept is not None and kept >= budget:
        done, policy = kept, copy / POLICY_FILE
        notice(f"{part.name}: trained ({done} frames; its acting weights are in {copy}, its checkpoint is not "
               f"in {run_dir})")
    else:
        done = ensure_trained(trainer, train_cfg, run_dir, root=root,
                              train_split=train_split, eval_split=eval_split, progress=progress, notice=notice,
                              backend=backend)
        _copy_run_files(run_dir, copy)
        policy = _keep_policy(run_dir, copy, done)
    eval_dir = eval_folder(out, part, done)
    checkpoint = _evaluation_checkpoint(eval_dir, policy)
    notice(f"{part.name}: evaluating {checkpoint} on {getattr(split, 'name', split)}")
    evaluate(part.agent, cfg, split, episodes_per_scene, workers, eval_dir, root=root,
             checkpoint=checkpoint, progress=progress, command=command, backend=backend)
    return PartResult(part, eval_dir / "summary.json", run_dir, done, copy)


def run_table(
    table: str,
    profile: str = "cpu",
    out: Path | str = "results/paper",
    *,
    runs_dir: Path | str = DEFAULT_RUNS,
    parts: Sequence[str] | None = None,
    frames: int | None = None,
    episodes_per_scene: int | None = None,
    workers: int = DEFAULT_EVAL_WORKERS,
    overrides: Sequence[str] = (),
    root: Path | str = DEFAULT_ROOT,
    train_split: str | SplitSpec | None = None,
    eval_split: str | SplitSpec | None = None,
    progress: bool = True,
    command: str | None = None,
    notice: Callable[[str], None] = print,
    backend: Backend = LOCAL,
) -> Path | None:
    """Run ``table`` ("table1", "table2", "table3"); returns the written table (``.md``),
    or None when ``parts`` named only some rows (run without it to write the table)."""
    from objnav.experiments.report import write_report

    spec = table_spec(table, parts)
    names = [p.name for p in spec.parts]
    if episodes_per_scene is None:
        episodes_per_scene = DEFAULT_EPISODES_PER_SCENE
    if workers < 1:
        raise ExperimentError(f"workers must be >= 1, got {workers}")
    out, runs_dir, root = Path(out), Path(runs_dir), Path(root)
    command = command if command is not None else shlex.join(["objnav", *sys.argv[1:]])
    selected = [part for part in spec.parts if not parts or part.name in parts]
    budget, full, own_budget = run_budget(spec, profile, overrides, frames)
    for part in selected:  # every part's settings are checked before anything is written
        part_config(profile, spec.trainer(part), overrides, budget)
        part_config(profile, part, overrides, budget, evaluation=True)
    # The number of episodes may change: the plan of N episodes per house is a prefix of
    # the plan of N + 1, and each evaluation folder keeps what it has.
    check_experiment(out, experiment_identity(profile, frames, overrides, eval_split))
    results = []
    for part in selected:
        results.append(run_part(spec, part, profile, out, runs_dir=runs_dir, frames=budget, own_budget=own_budget,
                                episodes_per_scene=episodes_per_scene, workers=workers, overrides=overrides,
                                root=root, train_split=train_split, eval_split=eval_split, progress=progress,
                                command=command, notice=notice, backend=backend))
    if parts and len(set(parts)) < len(set(names)):
        notice(f"{table}: ran {', '.join(parts)}; run `objnav experiment {table}` without --part to write the table")
        return None
    return write_report(spec, results, out, profile=profile, command=command, episodes_per_scene=episodes_per_scene,
                        frames_per_run=full if budget is None else budget)
