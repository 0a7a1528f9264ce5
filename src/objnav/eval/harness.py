"""``evaluate``: paired episodes of one agent on a split, in worker processes, resumable.

An evaluation folder holds ``run.json`` (what is being evaluated: agent, split, profile,
seed, checkpoint, full config), ``episodes.jsonl`` (one line per finished episode, appended
as episodes finish) and, at the end, ``summary.json`` / ``summary.md`` recomputed from the
log in plan order. Running again into the same folder continues where it stopped; a
folder holding another run is refused so results of different settings never mix
(the ``train`` section aside: no evaluation reads it).
Episodes come from the built-in dataset (``root``, ``split``) or from a user's Habitat
episode file and scenes folder (``episodes``, ``scenes``; :mod:`objnav.eval.user_episodes`),
which are only read.
Workers are spawned processes (:mod:`objnav.eval.local_pool`) or Ray actors; each builds its
own env and agents, starts on one contiguous share of the plan and, once its own is empty,
takes over half of the largest share left.
"""

from __future__ import annotations

import json
import logging
import shlex
import shutil
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Iterator, Sequence

import torch

from objnav.config import ConfigError, differences, to_dict, upgrade_stored
from objnav.eval.backend import LOCAL, Backend
from objnav.eval.local_pool import spawned_records
from objnav.eval.plan import EvalError, episode_key, plan_digest, select_episodes, share_bounds, split_for_workers
from objnav.eval.provenance import git_commit, machine_info
from objnav.eval.relabel import relabel_log
from objnav.eval.results import (EPISODES_FILE, RUN_FILE, SUMMARY_FILE, EpisodeLog, record_key, summarize_records,
                                 write_summary)
from objnav.eval.summary import EvalStats, EvalSummary, load_summary
from objnav.fileio import LOCK_FILE, atomic_write_bytes, folder_lock
from objnav.procs import terminate_as_interrupt
from objnav.eval.rollout import (
    WORKER_THREADS,
    AgentFactory,
    EvalSections,
    RegistryAgent,
    VideoSpec,
    WorkerJob,
    global_rng_state,
    run_job,
    set_global_rng_state,
)
from objnav.task.dataset import DEFAULT_ROOT, SplitSpec, check_scene_files, ensure_dataset, load_split, split_spec
from objnav.sim.scene_source import DEFAULT_SETTINGS, SceneSettings
from objnav.task.episodes import Episode
from objnav.eval import user_episodes

LOG = logging.getLogger("objnav.eval")
# (A user run's checked episodes, user_episodes.CHECKED_EPISODES, are rewritten by every run.)
OUTPUT_FILES = (RUN_FILE, EPISODES_FILE, SUMMARY_FILE, "summary.md")
VIDEO_DIR = "videos"
RUN_IDENTITY = ("agent", "split", "profile", "seed", "checkpoint", "config")
# A user run's inputs (scenes folder, episode file, scene settings, success region) are part
# of its identity too; a built-in dataset run has no such key, so its run.json is unchanged.
USER_INPUTS = "scenes"
# A checkpoint's acting weights (objnav.checkpoints.weights_digest): where both run.json files
# have them, they stand for the checkpoint instead of its path, so an evaluation continues
# in a moved or new checkout, or from the policy file exported from the same last.pt.
WEIGHTS = "weights"
# Config sections no evaluation reads (a learned agent's networks and policy input come from
# its checkpoint's stored drq / semexp sections): changing them, e.g. a longer
# train.total_frames, the tables' experiment budgets or a learner's rate, keeps a folder resumable.
IGNORED_CONFIG_SECTIONS = ("config.train.", "config.experiment.", "config.drq.", "config.semexp.")


def evaluate(
    agent_name: str,
    cfg: EvalSections,
    split: str | SplitSpec = "val",
    episodes_per_scene: int | None = None,
    workers: int = 1,
    out_dir: Path | str = "runs/eval",
    *,
    root: Path | str = DEFAULT_ROOT,
    seed: int | None = None,
    checkpoint: Path | str | None = None,
    video: int = 0,
    video_format: str = "gif",
    overwrite: bool = False,
    progress: bool = True,
    agent_factory: AgentFactory | None = None,
    command: str | None = None,
    episodes: Path | str | Sequence[Episode] | None = None,
    scenes: Path | str | None = None,
    scene_settings: SceneSettings = DEFAULT_SETTINGS,
    success_region: str = "auto",
    backend: Backend = LOCAL,
    say_interrupted: bool = True,
) -> EvalSummary:
    """Evaluate ``agent_name`` on the first ``episodes_per_scene`` episodes of each house.

    Returns the summary (also written to ``out_dir/summary.json``). ``seed`` defaults to
    ``cfg.seed``; ``agent_factory(cfg, seed) -> Agent`` replaces the registry lookup (for
    agents built in code; it must be picklable when ``workers > 1``). ``video``: record the
    first that many episodes of the plan into ``out_dir/videos``. ``command`` is recorded
    in the summary (default: this process's command line); the summary's ``seconds`` is
    this call's wall time, ``episode_seconds`` the sum over all logged episodes (a folder
    with nothing left to run keeps the summary of the call that finished it). Changing
    ``episodes_per_scene`` keeps a folder's finished episodes (the plan of N is a prefix
    of the plan of N + 1 per house); anything else that differs is refused. Bad input
    raises :class:`EvalError` before any episode runs. ``backend``: where the workers run
    (this machine's processes, or Ray actors: :mod:`objnav.eval.ray_backend`); the
    per-episode results do not depend on it.

    ``episodes`` (a Habitat episode file, a split file with ``content/``, or a list) with
    ``scenes`` (the folder their ``scene_id`` are relative to) replace ``root``/``split``:
    nothing is built and nothing is written there. ``scene_settings`` say how the scenes are
    read; ``success_region`` (auto, view_points, instances) where success is scored; the
    summary says which applied. ``say_interrupted=False``: a Ctrl-C or SIGTERM passes without
    this call's line (which tells to rerun the same command), for a caller whose command does
    not continue this evaluation (a training run's periodic one) to say what it kept.
    """
    started = time.perf_counter()
    seed = cfg.seed if seed is None else int(seed)
    out = Path(out_dir)
    _check_numbers(workers, video, episodes_per_scene)
    if video:
        from objnav.eval.video import check_video_format

        check_video_format(video_format)
    checkpoint = _check_checkpoint(checkpoint)
    factory = agent_factory or _registry_factory(agent_name, checkpoint)
    _probe_agent(agent_name, factory, cfg, seed)
    user = None
    if episodes is not None:
        scenes_dir = user_episodes.check_inputs(episodes, scenes, success_region)
        spec_name = user_episodes.split_name(episodes)
        scenes_identity = user_episodes.identity(episodes, scenes_dir, scene_settings, success_region)
    else:
        spec_name, scenes_identity = _check_split(split), None
    identity = {"agent": agent_name, "split": spec_name, "profile": cfg.profile, "seed": seed,
                "checkpoint": checkpoint, "config": to_dict(cfg),
                **({} if checkpoint is None else {WEIGHTS: _weights(checkpoint)}),
                **({} if scenes_identity is None else {USER_INPUTS: scenes_identity})}
    with folder_lock(out):
        if not overwrite:
            _check_out_dir(out, identity, type(cfg))  # before building anything
        root = Path(root)
        if episodes is not None:
            out.mkdir(parents=True, exist_ok=True)
            checked, user = user_episodes.prepare(episodes, scenes_dir, scene_settings, success_region, cfg, out)
            plan = select_episodes(checked, episodes_per_scene)
        else:
            ensure_dataset(root, split, progress=progress)
            plan = select_episodes(load_split(root, split), episodes_per_scene)
            check_scene_files(root, split, plan, cfg.sim, cfg.embodiment)  # the inputs, before anything is written
        log = _start_out_dir(out, identity, overwrite)
        stale = relabel_log(log, cfg.task.max_episode_steps)
        if stale:
            LOG.warning("%s: %d episodes' failure split re-derived by the step-limit rule (see objnav relabel)",
                        log.path, stale)
        done = _finished(log, plan)
        todo = [i for i, ep in enumerate(plan) if episode_key(ep) not in done]
        video_spec = None
        if video:
            video_spec = VideoSpec(frozenset(episode_key(ep) for ep in plan[:video]), out / VIDEO_DIR,
                                   video_format)
        shares = split_for_workers(todo, workers)
        if len(shares) > 1 and not backend.is_ray:  # spawned workers share one queue (work stealing)
            keys = [episode_key(plan[i]) for i in todo]
            jobs = [WorkerJob(cfg, root, split, keys, seed, factory, video_spec, w, user=user)
                    for w in range(len(shares))]
            bounds: list[int] | None = share_bounds(shares)
        else:
            jobs = [WorkerJob(cfg, root, split, [episode_key(plan[i]) for i in share], seed, factory, video_spec, w,
                              episodes=[plan[i] for i in share], user=user)
                    for w, share in enumerate(shares)]
            bounds = None
        _run_jobs(jobs, log, done, len(plan), agent_name, progress, backend, bounds, say_interrupted)
        records = _finished(log, plan)
        missing = [ep for ep in plan if episode_key(ep) not in records]
        if missing:
            raise EvalError(f"{log.path}: {len(missing)} planned episodes have no record "
                            f"(first: {missing[0].episode_id}); run again to finish them")
        ordered = [records[episode_key(ep)] for ep in plan]
        stats = summarize_records(ordered)
        if not todo and (previous := _unchanged_summary(out, stats, plan)) is not None:
            return previous  # nothing ran: the summary keeps the command, commit and time that made it
        summary = EvalSummary.from_stats(
            stats, agent=agent_name, split=spec_name, profile=cfg.profile,
            seed=seed, episodes_per_scene=episodes_per_scene, checkpoint=checkpoint,
            plan_digest=plan_digest(plan), workers=workers, backend=backend.kind.value,
            **({} if user is None else {"scenes": scenes_identity,
                                        "success_region": user_episodes.region_counts(plan, success_region)}),
            command=command if command is not None else shlex.join(sys.argv),
            **git_commit(), machine=machine_info(),
            seconds=round(time.perf_counter() - started, 3),
        )
        write_summary(out, summary)
        return summary


def _unchanged_summary(out: Path, stats: EvalStats, plan: Sequence[Episode]) -> EvalSummary | None:
    """The folder's summary.json if it already summarises exactly these records of this plan."""
    try:
        previous = load_summary(out / SUMMARY_FILE)
    except EvalError:  # none, or not one this objnav reads: written anew
        return None
    if previous.plan_digest != plan_digest(plan):
        return None
    return previous if previous.stats == stats else None


def _check_numbers(workers: int, video: int, episodes_per_scene: int | None) -> None:
    if workers < 1:
        raise EvalError(f"workers must be >= 1, got {workers}")
    if video < 0:
        raise EvalError(f"video must be >= 0 (number of episodes to record), got {video}")
    if episodes_per_scene is not None and episodes_per_scene < 1:
        raise EvalError(f"episodes_per_scene must be >= 1, got {episodes_per_scene}")


def _check_checkpoint(checkpoint: Path | str | None) -> str | None:
    if checkpoint is None:
        return None
    path = Path(checkpoint)
    if path.is_dir():
        raise EvalError(f"{path}: a folder, not a checkpoint file", file=path)
    if not path.is_file():
        raise EvalError(f"checkpoint not found: {path}")
    return str(path.resolve())


def _weights(checkpoint: str) -> str:
    from objnav.checkpoints import read_policy, weights_digest

    return weights_digest(read_policy(Path(checkpoint)))


def _check_split(split: str | SplitSpec) -> str:
    try:
        return split_spec(split).name
    except ValueError as err:
        raise EvalError(str(err)) from err


def _registry_factory(name: str, checkpoint: str | None) -> AgentFactory:
    from objnav.agents.registry import known_agents

    names = known_agents()
    if name not in names:
        raise EvalError(f"unknown agent '{name}' (known agents: {', '.join(names)})")
    return RegistryAgent(name, checkpoint)


def _probe_agent(name: str, factory: AgentFactory, cfg: EvalSections, seed: int) -> None:
    """Build one agent up front, so a bad name/argument fails before workers start."""
    try:
        factory(cfg, seed)
    except (TypeError, ValueError, FileNotFoundError, KeyError) as err:
        text = str(err)
        raise EvalError(text if text.startswith(f"agent '{name}'") else f"agent '{name}': {text}") from err


def _check_out_dir(out: Path, identity: dict[str, Any], config_cls: type[Any]) -> None:
    """Refuse a non-empty folder that is not a run of exactly this evaluation."""
    run_file = out / RUN_FILE
    if not (out.is_dir() and any(p.name != LOCK_FILE for p in out.iterdir())):
        return
    if not run_file.is_file():
        raise EvalError(f"{out}: output folder is not empty and holds no {RUN_FILE}; "
                        "pick an empty folder or pass --overwrite")
    try:
        old = json.loads(run_file.read_text())
    except ValueError as err:
        raise EvalError(f"{run_file}: not valid JSON ({err}); pass --overwrite to start over") from err
    diff = _differences(old, identity, config_cls)
    if diff:
        raise EvalError(f"{out} holds another evaluation ({'; '.join(diff[:5])}); "
                        "use another --out or pass --overwrite")


def _start_out_dir(out: Path, identity: dict[str, Any], overwrite: bool) -> EpisodeLog:
    """Clear our files when ``overwrite``; record what this run is; the log to append to."""
    if overwrite:
        for name in OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / VIDEO_DIR, ignore_errors=True)
    atomic_write_bytes(out / RUN_FILE, (json.dumps(identity, indent=1) + "\n").encode("utf-8"))
    return EpisodeLog(out / EPISODES_FILE)


def _differences(old: Any, new: dict[str, Any], config_cls: type[Any]) -> list[str]:
    """Human-readable 'field: was X, now Y' entries for the run identity (config flattened;
    ``config_cls``: the class of the evaluated config, which fills in what older files lack)."""
    if not isinstance(old, dict):
        return [f"{RUN_FILE} is not an object"]
    stored = {k: old.get(k) for k in RUN_IDENTITY}
    if old.get(WEIGHTS) is not None and new.get(WEIGHTS) is not None:  # the weights, wherever the file lies
        stored[WEIGHTS] = old[WEIGHTS]
        del stored["checkpoint"]
        new = {k: v for k, v in new.items() if k != "checkpoint"}
    else:  # a run.json of before weights were recorded: its checkpoint's path
        new = {k: v for k, v in new.items() if k != WEIGHTS}
    if USER_INPUTS in old or USER_INPUTS in new:
        stored[USER_INPUTS], new = old.get(USER_INPUTS), {**new, USER_INPUTS: new.get(USER_INPUTS)}
    if isinstance(stored["config"], dict):
        try:  # a run.json of an earlier objnav, in today's layout with today's defaults
            stored["config"] = upgrade_stored(stored["config"], config_cls, RUN_FILE)
        except ConfigError as err:
            return [str(err)]
    return differences(stored, new,
                       ignore=lambda key: key.startswith(IGNORED_CONFIG_SECTIONS),
                       order=lambda key: (key.startswith("config."), key))


def _finished(log: EpisodeLog, plan: Sequence[Episode]) -> dict[tuple[str, str], dict[str, Any]]:
    """Records of planned episodes already in the log (first record of each episode wins)."""
    wanted = {episode_key(ep) for ep in plan}
    out: dict[tuple[str, str], dict[str, Any]] = {}
    extra = 0
    for record in log.read(repair=True):
        key = record_key(record)
        if key not in wanted:
            extra += 1
        elif key not in out:
            out[key] = record
    if extra:
        LOG.warning("%s: %d records are not in this plan (other episodes_per_scene?) and are left out",
                    log.path, extra)
    return out


def _run_jobs(jobs: list[WorkerJob], log: EpisodeLog, done: dict[tuple[str, str], dict[str, Any]],
              total: int, agent_name: str, progress: bool, backend: Backend = LOCAL,
              bounds: list[int] | None = None, say_interrupted: bool = True) -> None:
    """Run the jobs (inline for one, spawned processes sharing ``bounds`` for more, or Ray
    actors), logging records as they come."""
    from tqdm import tqdm

    successes = sum(bool(r["success"]) for r in done.values())
    count = len(done)
    with tqdm(total=total, initial=count, desc=f"eval {agent_name}", unit="ep", disable=not progress,
              dynamic_ncols=True) as bar, terminate_as_interrupt(), ExitStack() as cleanup:
        if count:
            bar.set_postfix(success=f"{successes / count:.3f}")
        records = _records(jobs, log.path, backend, bounds, cleanup)
        try:
            for record in records:
                log.append(record)
                count += 1
                successes += bool(record["success"])
                bar.update(1)
                bar.set_postfix(success=f"{successes / count:.3f}")
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: every finished episode is in the log already
            if say_interrupted:
                bar.write(f"interrupted: {count} of {total} episodes are in {log.path}; "
                          "run the same command again to continue", file=sys.stderr)
            raise
        finally:
            records.close()  # the workers end now, not whenever the generator is collected


def _records(jobs: list[WorkerJob], log_path: Path, backend: Backend, bounds: list[int] | None,
             cleanup: ExitStack) -> Iterator[dict[str, Any]]:
    """The jobs' records as they finish; what must be closed after them goes on ``cleanup``
    (a Ray session) or is closed with this generator (local workers)."""
    if not jobs:
        return
    if backend.is_ray:
        from objnav.eval.ray_backend import ray_records

        yield from ray_records(jobs, backend, cleanup)
        return
    if len(jobs) == 1:  # in this process: leave its thread count and random streams as they were
        threads, rng = torch.get_num_threads(), global_rng_state()
        torch.set_num_threads(WORKER_THREADS)
        try:
            yield from run_job(jobs[0])
        finally:
            torch.set_num_threads(threads)
            set_global_rng_state(rng)
        return
    yield from spawned_records(jobs, log_path, bounds)
