"""Running planned episodes in one process: env, agent, seeds, optional video, records.

A worker gets its share of the plan (a few houses; an idle worker takes half of another's
remaining share), builds its own ``ObjectNavEnv`` (an Embree scene cannot be pickled)
and, for every episode, a fresh agent seeded from the episode's identity
(:func:`objnav.eval.plan.episode_seed`): no state or random stream crosses episodes, so
results do not depend on how the plan was cut into workers, on which worker ran an
episode, or on resuming. Video recording is a separate object that the loop touches only when asked.
"""

from __future__ import annotations

import random
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol

import numpy as np
import torch

from objnav.agents.base import Agent
from objnav.agents.config import AgentSections
from objnav.agents.episode import run_episode as agent_episode
from objnav.clock import Span, StopWatch
from objnav.eval.plan import EpisodeKey, episode_key, episode_seed, take_next
from objnav.eval.results import make_record
from objnav.eval.user_episodes import UserEpisodes
from objnav.sim.gltf_labels import UnknownCategoryWarning
from objnav.procs import error_report, leave_signals_to_parent, watch_parent
from objnav.sim.config import SimConfig
from objnav.task.config import TaskConfig
from objnav.task.dataset import SplitSpec
from objnav.task.episodes import Episode
from objnav.task.robot_config import RobotConfig
from objnav.types import Action


class EvalSections(AgentSections, Protocol):
    """The sections an evaluation reads (the run config of :mod:`objnav.train.config` has them)."""

    profile: str
    seed: int
    sim: SimConfig
    task: TaskConfig
    robot: RobotConfig


AgentFactory = Callable[[EvalSections, int], Agent]
# A worker keeps this many houses loaded; its share of the plan is grouped by house.
WORKER_CACHED_HOUSES = 2
SCENES_DIR = "scenes"  # episode scene_ids are relative to root/scenes (objnav.task.dataset)
WORKER_THREADS = 1  # two cores: one torch/BLAS thread per worker (SPEC section 7)


@dataclass(frozen=True)
class RegistryAgent:
    """Builds a registry agent by name; a plain picklable value for spawned workers."""

    name: str
    checkpoint: str | None = None

    def __call__(self, cfg: EvalSections, seed: int) -> Agent:
        from objnav.agents.registry import make_agent

        kwargs: dict[str, Any] = {"checkpoint": self.checkpoint} if self.checkpoint else {}
        return make_agent(self.name, cfg, seed, **kwargs)


@dataclass(frozen=True)
class VideoSpec:
    """Which episodes get a video, where, and in which container."""

    keys: frozenset[EpisodeKey]
    out_dir: Path
    fmt: str = "gif"


@dataclass
class WorkerJob:
    """One worker's episodes; a small picklable value.

    Spawned workers get the episode keys and read the split's episode files themselves
    (a few hundred episodes with their goals are a large pickle, and a pipe write blocks
    until the child reads it): the keys of every worker's episodes, which they share
    (:mod:`objnav.eval.local_pool`). The inline job of a one-worker run and a Ray actor's
    job pass their own share's ``episodes``.
    """

    cfg: EvalSections
    root: Path
    split: str | SplitSpec
    keys: list[EpisodeKey]
    seed: int
    agent_factory: AgentFactory
    video: VideoSpec | None = None
    worker_id: int = 0
    episodes: list[Episode] | None = None
    user: UserEpisodes | None = None  # a user's scenes and checked episodes instead of root/split

    @property
    def scenes_dir(self) -> Path:
        """Where the job's scenes are: a user's scenes folder, or the dataset's ``root/scenes``."""
        return self.user.scenes_dir if self.user is not None else Path(self.root) / SCENES_DIR

    def resolve_episodes(self) -> list[Episode]:
        """The job's episodes in plan order."""
        if self.episodes is not None:
            return self.episodes
        from objnav.task.dataset import load_split
        from objnav.task.episodes import load_episodes

        source = load_episodes(self.user.episodes_file) if self.user else load_split(self.root, self.split)
        by_key = {episode_key(ep): ep for ep in source}
        missing = [k for k in self.keys if k not in by_key]
        if missing:
            raise RuntimeError(f"{self.root}: episode '{missing[0][1]}' of '{missing[0][0]}' is no longer in the split")
        return [by_key[k] for k in self.keys]


def global_rng_state() -> tuple[Any, Any, Any]:
    """The global generators' states, so an inline evaluation can leave them as it found them."""
    return random.getstate(), np.random.get_state(), torch.get_rng_state()


def set_global_rng_state(state: tuple[Any, Any, Any]) -> None:
    random.setstate(state[0])
    np.random.set_state(state[1])
    torch.set_rng_state(state[2])


def seed_everything(seed: int) -> None:
    """Seed the global generators too, for agents that draw from them."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


class VideoObserver:
    """Records an episode's frames when it is one the video spec names (else does nothing)."""

    def __init__(self, video: VideoSpec | None, episode: Episode) -> None:
        self.video = video if video is not None and episode_key(episode) in video.keys else None
        self.recorder: Any = None

    def start(self, env: Any, obs: dict[str, Any], info: dict[str, Any], agent: Agent) -> None:
        if self.video is not None:
            from objnav.eval.video import EpisodeRecorder

            self.recorder = EpisodeRecorder(env, self.video.out_dir, self.video.fmt)
            self.recorder.add(obs, info, agent, None)

    def step(self, obs: dict[str, Any], reward: float, terminated: bool, truncated: bool, info: dict[str, Any],
             agent: Agent, action: Action) -> None:
        if self.recorder is not None:
            self.recorder.add(obs, info, agent, action)


def run_episode(env: Any, index: int, cfg: EvalSections, seed: int, agent_factory: AgentFactory,
                video: VideoSpec | None = None, watch: StopWatch | None = None) -> dict[str, Any]:
    """Run episode ``index`` of ``env`` to its end; returns its log record, whose seconds
    leave out the time ``watch`` saw the process stopped (``--status`` times episodes by them)."""
    span = Span(watch)
    ep = env.episodes[index]
    s = episode_seed(seed, ep)
    seed_everything(s)
    agent = agent_factory(cfg, s)
    observer = VideoObserver(video, ep)
    try:
        agent_episode(env, agent, cfg.mapping, options={"episode_index": index}, seed=s, observer=observer)
    except BaseException:
        if observer.recorder is not None:
            observer.recorder.abort()
        raise
    if observer.recorder is not None:
        observer.recorder.close()
    return make_record(env.episode_result(), span.running_s())


def job_env(job: WorkerJob, scenes_dir: Path | None = None) -> Any:
    """The env of the job's episodes (houses from ``scenes_dir``, default ``root/scenes``)."""
    from objnav.task.env import ObjectNavEnv

    user = job.user  # a user's scenes folder and how to read it
    extra: dict[str, Any] = {} if user is None else {"scene_settings": user.settings,
                                                     "success_region": user.success_region}
    return ObjectNavEnv(job.resolve_episodes(), scenes_dir or job.scenes_dir, sim_cfg=job.cfg.sim,
                        task_cfg=job.cfg.task, body=job.cfg.embodiment, robot_cfg=job.cfg.robot,
                        max_cached_houses=WORKER_CACHED_HOUSES, **extra)


def run_job(job: WorkerJob, board: Any = None) -> Iterator[dict[str, Any]]:
    """Records of the job's episodes: all of them in plan order, or, with a shared ``board``
    (a locked ``multiprocessing.Array`` of shares, see :func:`objnav.eval.plan.take_next`),
    the positions this worker takes from it until every share is empty."""
    episodes = job.resolve_episodes()
    env = job_env(job)
    try:
        with StopWatch() as watch:
            positions: Iterator[int] = iter(range(len(episodes))) if board is None else _taken(board, job.worker_id)
            for i in positions:
                yield run_episode(env, i, job.cfg, job.seed, job.agent_factory, job.video, watch)
    finally:
        env.close()


def _taken(board: Any, worker: int) -> Iterator[int]:
    while True:
        with board.get_lock():
            i = take_next(board, worker)
        if i is None:
            return
        yield i


def worker_main(worker_id: int, inbox: Any, queue: Any, board: Any = None) -> None:
    """Entry point of a spawned worker: its :class:`WorkerJob` from ``inbox``, then
    ("episode", record) messages on ``queue``, then "done". With a ``board``, the job holds
    every worker's episodes and the worker takes its positions from the board.

    The job comes through a queue, not the start-up pipe (a learned agent's weights are
    megabytes, and multiprocessing waits for a child to read all of that pipe, forever if
    it dies meanwhile). An exception goes back as :func:`objnav.procs.error_report` makes
    it (a user error as itself, a bug as its traceback text) so the parent stops the run
    with the worker's own error; the worker exits by itself once its parent is gone.
    """
    watch_parent()
    leave_signals_to_parent()
    try:
        torch.set_num_threads(WORKER_THREADS)
        warnings.simplefilter("ignore", UnknownCategoryWarning)  # the parent reported them when checking
        for record in run_job(inbox.get(), board):
            queue.put(("episode", worker_id, record))
        queue.put(("done", worker_id, None))
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises
        kind, payload = error_report(err)
        queue.put((kind, worker_id, payload))
