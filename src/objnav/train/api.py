"""``train(agent, cfg, out_dir)``: set up and run one training run (DrQ or SemExp's PPO).

A run folder holds ``config.yaml`` (the resolved config), ``metrics.csv`` (+ ``tb/`` with
TensorBoard), ``last.pt`` (+ ``replay_<frames>.pt``), ``eval/frames_<N>/`` (each periodic
val evaluation, the harness's own files) and ``learning_curve.png``. A folder that holds
a run is refused unless ``resume`` (continue it) or ``overwrite`` (start it again).

Resuming takes everything from ``last.pt``; the config given must equal the stored one
except for :data:`RESUMABLE_FIELDS` (e.g. a larger ``train.total_frames`` extends a run).
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any, Callable

import torch
import yaml

from objnav.agents.learned import LearnedAgentFactory, effective_mapping
from objnav.checkpoints import KINDS, TrainingCheckpoint, read_checkpoint
from objnav.config import differences, to_dict, upgrade_stored
from objnav.devices import require_device
from objnav.errors import UserError, WorkerLostError
from objnav.eval.backend import LOCAL, Backend
from objnav.eval.plan import plan_digest, select_episodes
from objnav.eval.rollout import seed_everything
from objnav.fileio import atomic_write_text, folder_lock
from objnav.mapping.policy_maps import policy_channels
from objnav.perception.factory import check_segmenter
from objnav.perception.learned import WeightsError
from objnav.task.dataset import DEFAULT_ROOT, SplitSpec, check_scene_files, ensure_dataset, load_split, split_spec
from objnav.sim.scene_source import DEFAULT_SETTINGS, SceneSettings
from objnav.train.checkpoint import LAST_CHECKPOINT, REPLAY_PREFIX
from objnav.train.config import Config
from objnav.train.curve import plot_learning_curve
from objnav.train.episodes import StreamState, select_houses, select_scene_houses, stream_episodes, stream_houses
from objnav.train.learner import Learner
from objnav.train.loop import EVAL_DIR, TrainingLoop, frozen_state
from objnav.train.metrics_log import METRICS_FILE, TENSORBOARD_DIR, MetricsLog, read_metrics
from objnav.train.workers import WorkerSpec, make_pool

RUN_CONFIG = "config.yaml"
CURVE_FILE = "learning_curve.png"
RUN_FILES = (LAST_CHECKPOINT, METRICS_FILE, RUN_CONFIG, CURVE_FILE)
RUN_DIRS = (TENSORBOARD_DIR, EVAL_DIR)
# Settings a resumed run may change: none of them alters what the run computes.
RESUMABLE_FIELDS = ("train.total_frames", "train.pool", "train.processes", "train.eval_workers",
                    "train.checkpoint_every_frames", "train.learner_threads", "experiment.ablation_frames")
MAX_LISTED_DIFFERENCES = 5


class TrainError(UserError, ValueError):
    """Bad training input (agent, run folder, resume); the message says what and where."""


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What a finished (or stopped) :func:`train` call did: its counters, its speed and its files.

    ``wall_s`` counts the time the run was stopped (``paused_s``, SIGSTOP);
    ``train_frames_per_s`` is over the training rounds only (periodic evaluations and
    pauses left out), the rate ``train.total_frames`` is sized from. ``collect_seconds``:
    the learner's wait for the workers; ``update_seconds``: its updates.
    """

    agent: str
    run_dir: Path
    frames: int
    decisions: int
    episodes: int
    updates: int
    rounds: int
    wall_s: float
    paused_s: float
    train_frames_per_s: float | None
    collect_seconds: float
    update_seconds: float
    checkpoint: Path  # last.pt: the run's result
    learning_curve: Path | None
    last_eval_frames: int  # frames at the last periodic evaluation (-1: none ran)

    def as_dict(self) -> dict[str, Any]:
        """The fields for JSON (paths as strings): benchmark printouts keep a run's figures."""
        return {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(self).items()}


def device_notice(device: str, cuda_available: bool) -> str | None:
    """A note when a GPU sits idle beside a CPU learner (a paper-sized update takes ~5 s on a CPU)."""
    if device == "cpu" and cuda_available:
        return "note: a CUDA GPU is available but the learner runs on the CPU; train.device=cuda puts it on the GPU"
    return None


def resolve_config(cfg: Config, kind: str) -> Config:
    """The config a run of ``kind`` really uses (``drq.goal_map_channel`` -> the mapping)."""
    return dataclasses.replace(cfg, mapping=effective_mapping(cfg, kind))


def make_learner(kind: str, cfg: Config, in_channels: int) -> Learner:
    if kind == "drq":
        from objnav.train.drq_trainer import DrqLearner

        return DrqLearner(cfg, in_channels)
    from objnav.train.ppo_trainer import PpoLearner

    return PpoLearner(cfg, in_channels)


def config_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """'key: was X, now Y' for every setting that differs, the resumable ones left out."""
    return differences(upgrade_stored(old, Config, "the checkpoint's config"), new, ignore=lambda key: key in RESUMABLE_FIELDS)


def _split(split: str | SplitSpec) -> SplitSpec:
    try:
        return split_spec(split)
    except ValueError as err:
        raise TrainError(str(err)) from err


def _resume_point(run_dir: Path, resume: bool, overwrite: bool) -> TrainingCheckpoint | None:
    """The checkpoint to resume from, or None for a fresh run (nothing is deleted here).

    A folder whose run stopped before its first checkpoint has nothing to continue: the
    same command starts it again. One with a ``last.pt`` needs ``--resume`` or ``--overwrite``.
    """
    last = run_dir / LAST_CHECKPOINT
    if resume:
        if not last.exists():  # a folder there is read_checkpoint's error: "a folder, not a checkpoint file"
            raise TrainError(f"nothing to resume: {last} not found (run without --resume to start the run)",
                             file=last)
        return read_checkpoint(last)
    if last.is_file() and not overwrite:
        raise TrainError(f"{run_dir} holds a training run ({LAST_CHECKPOINT} at its last checkpoint); pass --resume "
                         "to continue it, --overwrite to start it again, or choose another --out", file=last)
    return None


def _clear_run(run_dir: Path, notice: Callable[[str], None]) -> None:
    """Remove an earlier run's files before a fresh start."""
    left = [name for name in (*RUN_FILES, *RUN_DIRS) if (run_dir / name).exists()]
    if left and not (run_dir / LAST_CHECKPOINT).exists():
        notice(f"{run_dir}: starting again (the earlier run stopped before its first checkpoint; "
               f"its {', '.join(left)} are replaced)")
    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in RUN_DIRS:
        shutil.rmtree(run_dir / name, ignore_errors=True)
    for path in run_dir.glob(f"{REPLAY_PREFIX}*"):
        path.unlink()
    return None


@dataclasses.dataclass
class PeriodicEval:
    """Evaluates the learner's current weights (greedy) on val; the numbers go into the curve."""

    kind: str
    cfg: Config
    learner: Learner
    in_channels: int
    run_dir: Path
    root: Path
    split: SplitSpec
    backend: Backend = LOCAL

    def __call__(self, frames: int) -> dict[str, float]:
        from objnav.eval.harness import evaluate

        weights = frozen_state(self.learner.policy_state())
        factory = LearnedAgentFactory(self.kind, to_dict(self.cfg), self.in_channels, weights,
                                      source=f"{self.run_dir} at {frames} frames")
        tc = self.cfg.train
        summary = evaluate(self.kind, self.cfg, self.split, tc.eval_episodes_per_scene, tc.eval_worker_count(),
                           self.run_dir / EVAL_DIR / f"frames_{frames:012d}", root=self.root, seed=self.cfg.seed,
                           overwrite=True, progress=False, agent_factory=factory,
                           command=f"objnav train (periodic evaluation at {frames} frames)", backend=self.backend,
                           say_interrupted=False)  # the trainer says what a stop kept
        return {"eval_success": summary.success.mean, "eval_spl": summary.spl.mean,
                "eval_dts": summary.dts.mean, "eval_episodes": summary.episodes}


def train(
    agent: str,
    cfg: Config,
    out_dir: Path | str,
    *,
    root: Path | str = DEFAULT_ROOT,
    resume: bool = False,
    overwrite: bool = False,
    train_split: str | SplitSpec | None = None,
    eval_split: str | SplitSpec | None = None,
    progress: bool = True,
    tensorboard: bool = True,
    plot: bool = True,
    notice: Callable[[str], None] = print,
    episodes: Path | str | None = None,
    scenes: Path | str | None = None,
    scene_settings: SceneSettings = DEFAULT_SETTINGS,
    success_region: str = "auto",
    backend: Backend = LOCAL,
) -> TrainResult:
    """Train ``agent`` ("drq" or "semexp") under ``cfg`` into ``out_dir``; returns its :class:`TrainResult`.

    ``episodes`` (a Habitat episode file or split) with ``scenes`` (their scenes folder)
    replace the built-in train split: ``train.houses`` then picks among their scenes, by
    file stem. Periodic evaluation stays on the built-in ``eval_split`` under ``root``.

    ``train_split`` / ``eval_split`` (default: ``cfg.train``'s split names) may be a
    :class:`SplitSpec` of one's own (tests).
    ``backend``: where the rollouts and periodic evaluations run (local processes or Ray
    actors); the run's results do not depend on it.
    """
    if agent not in KINDS:
        raise TrainError(f"unknown agent '{agent}' for training (choose one of {', '.join(KINDS)})")
    cfg = resolve_config(cfg, agent)
    try:  # here, or a CPU-only torch asked for cuda fails as a traceback in the first network built
        require_device("train.device", cfg.train.device)
    except ValueError as err:
        raise TrainError(str(err)) from None
    run_dir, root = Path(out_dir), Path(root)
    with folder_lock(run_dir):
        return _train_held(agent, cfg, run_dir, root, resume, overwrite, train_split, eval_split, progress,
                           tensorboard, plot, notice, backend, episodes, scenes, scene_settings, success_region)


def _train_held(agent: str, cfg: Config, run_dir: Path, root: Path, resume: bool, overwrite: bool,
                train_split: str | SplitSpec | None, eval_split: str | SplitSpec | None, progress: bool,
                tensorboard: bool, plot: bool, notice: Callable[[str], None], backend: Backend,
                episodes: Path | str | None, scenes: Path | str | None, scene_settings: SceneSettings,
                success_region: str) -> dict[str, Any]:
    """:func:`train` once ``run_dir`` is held: every input is checked before anything is written."""
    ckpt = _resume_point(run_dir, resume, overwrite)
    if ckpt is not None:
        if ckpt.kind != agent:
            raise TrainError(f"{run_dir / LAST_CHECKPOINT} is a '{ckpt.kind}' run, not '{agent}'")
        diff = config_differences(ckpt.config, to_dict(cfg))
        if diff:
            raise TrainError(f"{run_dir / LAST_CHECKPOINT} was trained with another config "
                             f"({'; '.join(diff[:MAX_LISTED_DIFFERENCES])}); only "
                             f"{', '.join(RESUMABLE_FIELDS)} may change on --resume")
        if len(ckpt.streams) != cfg.train.workers:
            raise TrainError(f"{run_dir / LAST_CHECKPOINT}: field 'streams' holds {len(ckpt.streams)} env streams, "
                             f"its config's train.workers is {cfg.train.workers}", file=run_dir / LAST_CHECKPOINT,
                             field="streams")
    # The log the resumed run keeps, read now: a damaged one fails before anything is written.
    metrics = None if ckpt is None else read_metrics(run_dir / METRICS_FILE)
    note = device_notice(cfg.train.device, torch.cuda.is_available())
    if note:
        notice(note)
    try:  # read here, or a missing file would first fail in every worker, after they started
        check_segmenter(cfg.perception)
    except WeightsError as err:
        raise TrainError(f"perception.kind '{cfg.perception.kind}': {err}") from None
    train_spec = _split(train_split or cfg.train.train_split)
    eval_spec = _split(eval_split or cfg.train.eval_split)
    user = None
    if episodes is None:
        ensure_dataset(root, train_spec, progress=progress, sim_cfg=cfg.sim, body=cfg.embodiment)
    if cfg.train.eval_every_frames > 0:  # built now, with a progress bar, not at the first evaluation
        ensure_dataset(root, eval_spec, progress=progress, sim_cfg=cfg.sim, body=cfg.embodiment)
    if episodes is None:
        train_episodes = load_split(root, train_spec)
        houses = select_houses(train_spec, cfg.train)
    else:
        train_episodes, user = _user_episodes(episodes, scenes, scene_settings, success_region, cfg, run_dir)
        houses = select_scene_houses(train_episodes, cfg.train)
    if ckpt is not None and list(ckpt.houses) != houses:
        raise TrainError(f"{run_dir / LAST_CHECKPOINT} trained on houses {ckpt.houses}, this split gives {houses}")
    per_stream = stream_episodes(train_episodes, stream_houses(houses, cfg.train.workers))
    digests = [plan_digest(eps) for eps in per_stream]
    if ckpt is not None and list(ckpt.episode_digests) != digests:
        raise TrainError(f"{run_dir / LAST_CHECKPOINT}: the training episodes of {root} changed since the "
                         "checkpoint (dataset rebuilt?); the run cannot continue its episode sequence")
    if episodes is None:  # a user's episodes were checked against their scenes by _user_episodes
        check_scene_files(root, train_spec, [ep for eps in per_stream for ep in eps], cfg.sim, cfg.embodiment)
    if cfg.train.eval_every_frames > 0:
        evaluated = select_episodes(load_split(root, eval_spec), cfg.train.eval_episodes_per_scene)
        check_scene_files(root, eval_spec, evaluated, cfg.sim, cfg.embodiment)
    if ckpt is None:
        _clear_run(run_dir, notice)
    in_channels = policy_channels(cfg.mapping)
    threads = torch.get_num_threads()
    # From here on the learner's thread count: even the initial weights (orthogonal init
    # by QR) differ in their last bits with the number of threads.
    torch.set_num_threads(cfg.train.learner_threads)
    try:
        return _run(agent, cfg, run_dir, root, ckpt, houses, per_stream, digests, in_channels, eval_spec,
                    progress, tensorboard, plot, notice, backend, user, metrics)
    finally:
        torch.set_num_threads(threads)


def _user_episodes(episodes: Path | str, scenes: Path | str | None, settings: SceneSettings, success_region: str,
                   cfg: Config, run_dir: Path) -> tuple[list[Any], Any]:
    """A user's training episodes, checked against their scenes (the checked copy goes in the run folder)."""
    from objnav.eval import user_episodes

    scenes_dir = user_episodes.check_inputs(episodes, scenes, success_region)
    run_dir.mkdir(parents=True, exist_ok=True)
    return user_episodes.prepare(episodes, scenes_dir, settings, success_region, cfg, run_dir)


def _run(agent: str, cfg: Config, run_dir: Path, root: Path, ckpt: TrainingCheckpoint | None, houses: list[str],
         per_stream: list, digests: list[str], in_channels: int, eval_spec: SplitSpec, progress: bool,
         tensorboard: bool, plot: bool, notice: Callable[[str], None], backend: Backend,
         user: Any = None, metrics: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    learner = make_learner(agent, cfg, in_channels)
    streams = [StreamState.start(s, len(eps), cfg.seed) for s, eps in enumerate(per_stream)]
    evaluator = None
    if cfg.train.eval_every_frames > 0:
        evaluator = PeriodicEval(agent, cfg, learner, in_channels, run_dir, root, eval_spec, backend)
    loop = TrainingLoop(cfg, learner, None, streams, run_dir, in_channels, houses, evaluator, progress)
    loop.episode_digests = digests
    if ckpt is not None:
        loop.restore(ckpt, notice)
    else:  # the learner process's global generators, which its checkpoints store, from the run's seed
        seed_everything(cfg.seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / RUN_CONFIG, yaml.safe_dump(to_dict(cfg), sort_keys=False))
    log = MetricsLog(run_dir, resume_frames=None if ckpt is None else loop.counters.frames,
                     tensorboard=tensorboard, notice=notice, rows=metrics)
    data = {} if user is None else {"scene_settings": user.settings, "success_region": user.success_region}
    spec = WorkerSpec(cfg, agent, in_channels, user.scenes_dir if user else root / "scenes", per_stream, **data)
    loop.pool = make_pool(spec, cfg.train.use_processes(), backend, cfg.train.processes)
    try:
        loop.run(log)
    except WorkerLostError as err:
        again = ("with --resume to continue from its last checkpoint" if (run_dir / LAST_CHECKPOINT).is_file()
                 else "to start it again")
        raise WorkerLostError(f"{run_dir}: {err.line()}; rerun the same command {again}", file=run_dir) from None
    finally:
        loop.pool.close()
        log.close()
    curve = plot_learning_curve(run_dir, run_dir / CURVE_FILE) if plot else None
    c = loop.counters
    return TrainResult(
        agent=agent, run_dir=run_dir, frames=c.frames, decisions=c.decisions, episodes=c.episodes,
        updates=learner.updates, rounds=c.rounds, wall_s=c.wall_s, paused_s=c.paused_s,
        train_frames_per_s=c.frames / c.train_s if c.train_s > 0 else None,
        collect_seconds=c.collect_s, update_seconds=learner.update_seconds, checkpoint=run_dir / LAST_CHECKPOINT,
        learning_curve=curve, last_eval_frames=loop.last_eval_frames,
    )
