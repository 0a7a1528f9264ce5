"""Evaluation on Ray: one actor per worker job, one episode per call, restarts on loss.

Each actor owns its job's env (only that share's houses), builds a fresh agent per
episode exactly as a local worker does (:func:`objnav.eval.rollout.run_episode`, seeded
from the episode's identity), and returns the episode's log record. The driver keeps
:data:`IN_FLIGHT` episodes queued per actor so an actor never waits for the network, and
yields records as they arrive; the harness appends them to ``episodes.jsonl``.

An actor whose own share is done and that has nothing in flight takes over the back half
of the largest queue left (:meth:`RayEvaluation._take_over`): it gets those episodes and the
files of their houses it lacks, so no actor idles while another has a queue.

A lost actor (killed, its node gone) is replaced by a new one (a new incarnation, seeded
by :func:`objnav.eval.backend.worker_seed`); the episodes it had not returned go to the
new actor in plan order. A record is yielded only from a call of the live incarnation, so
every planned episode is logged once: none lost, none twice. An episode that raises stops
the run with the worker's error, as locally; ``backend.max_restarts`` bounds the restarts
of each worker. The driver replaces actors itself rather than through Ray's own
``max_restarts``: Ray would rerun the constructor with the same arguments, so the new
incarnation could neither know its restart count nor be sent its files again. Videos
are recorded in the actor's own folder and come back as bytes, so they work when the
output folder is not shared.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from collections import deque
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Iterator

import torch

from objnav.clock import StopWatch
from objnav.errors import WorkerLostError
from objnav.eval.backend import (
    Backend,
    DataFile,
    Shipper,
    WorkerData,
    check_capacity,
    describe,
    house_files,
    ray_session,
    worker_seed,
)
from objnav.eval.plan import episode_key
from objnav.eval.rollout import WORKER_THREADS, RegistryAgent, VideoSpec, WorkerJob, job_env, \
    run_episode, seed_everything
from objnav.fileio import atomic_write_bytes
from objnav.task.episodes import Episode

IN_FLIGHT = 2  # episodes queued on each actor: the next starts while a record travels back
VIDEO_PREFIX = "objnav-ray-video-"


def lost_worker_errors(ray: Any) -> tuple[type[BaseException], ...]:
    """Ray's errors that mean "the worker is gone", as opposed to "the work raised"."""
    e = ray.exceptions
    return (e.RayActorError, e.WorkerCrashedError, e.ObjectLostError)


class EvalActor:
    """A Ray actor running one job's episodes by plan position."""

    def __init__(self, job: WorkerJob, files: tuple[DataFile, ...], backend: Backend, restarts: int) -> None:
        torch.set_num_threads(WORKER_THREADS)
        seed_everything(worker_seed(job.seed, job.worker_id, restarts))
        self.job, self.data = job, WorkerData(files, backend.data)
        self.env: Any = None
        self.factory = job.agent_factory
        self.factory_ready = False
        self.video_dir: Path | None = None
        self.watch = StopWatch().start()  # for the actor's life: episodes' seconds leave its stops out

    def needs(self) -> list[str]:
        return self.data.needs()

    def receive(self, path: str, data: bytes) -> None:
        self.data.receive(path, data)

    def adopt(self, episodes: list[Episode], files: tuple[DataFile, ...]) -> list[str]:
        """Take over ``episodes`` of another worker's share (they follow this job's own, by
        position); returns the paths of the files this worker still needs sent."""
        self.job = dataclasses.replace(self.job, episodes=[*(self.job.episodes or []), *episodes])
        if self.env is not None:
            self.env.close()
            self.env = None  # rebuilt with every episode on the next run
        return self.data.add(files)

    def _setup(self) -> None:
        job = self.job
        if not self.factory_ready and isinstance(self.factory, RegistryAgent) and self.factory.checkpoint:
            local = self.data.local(Path(self.factory.checkpoint))
            self.factory = dataclasses.replace(self.factory, checkpoint=str(local))
        self.factory_ready = True
        self.env = job_env(job, self.data.local(job.scenes_dir))

    def run(self, index: int) -> tuple[dict[str, Any], dict[str, bytes]]:
        """Episode ``index`` of the job: its record, and its video files (name -> bytes)."""
        if self.env is None:
            self._setup()
        video = self.job.video
        if video is not None:
            self.video_dir = self.video_dir or Path(tempfile.mkdtemp(prefix=VIDEO_PREFIX))
            video = dataclasses.replace(video, out_dir=self.video_dir)
        record = run_episode(self.env, index, self.job.cfg, self.job.seed, self.factory, video, self.watch)
        files: dict[str, bytes] = {}
        if self.video_dir is not None:
            for path in sorted(self.video_dir.iterdir()):
                files[path.name] = path.read_bytes()
                path.unlink()
        return record, files

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
        self.data.close()
        if self.video_dir is not None:
            shutil.rmtree(self.video_dir, ignore_errors=True)


def job_files(job: WorkerJob) -> list[Path]:
    """What a job's actor reads: its houses and, for a registry agent, its checkpoint."""
    paths = house_files(Path(job.scenes_dir).resolve(), [ep.scene_id for ep in job.resolve_episodes()])
    factory = job.agent_factory
    if isinstance(factory, RegistryAgent) and factory.checkpoint:
        paths.append(Path(factory.checkpoint).resolve())
    return paths


class RayEvaluation:
    """Driver side of one evaluation: actors, the queue of each, restarts."""

    def __init__(self, ray: Any, jobs: list[WorkerJob], backend: Backend) -> None:
        self.ray, self.backend = ray, backend
        check_capacity(ray, len(jobs), backend)
        # Absolute paths: a worker's working folder is not the driver's.
        self.jobs = [dataclasses.replace(job, root=Path(job.root).resolve(), episodes=job.resolve_episodes())
                     for job in jobs]
        paths = [job_files(job) for job in self.jobs]
        unique = sorted({p for ps in paths for p in ps})
        # Each file hashed once, whatever the jobs share (and whoever takes a share over).
        self.described = dict(zip(unique, describe(unique)))
        self.files = [tuple(self.described[p] for p in ps) for ps in paths]
        self.actor_class = ray.remote(num_cpus=backend.worker_cpus)(EvalActor)
        self.lost = lost_worker_errors(ray)
        self.shipper = Shipper(ray)
        self.restarts = [0] * len(self.jobs)
        self.todo = [deque(range(len(job.episodes or []))) for job in self.jobs]
        self.actors: list[Any] = [None] * len(self.jobs)
        self.pending: dict[Any, tuple[int, int]] = {}  # call -> (worker, position in its job)
        self.restarts_total = 0

    def _start(self, w: int) -> None:
        """A new incarnation of worker ``w``, with its files, fed its first episodes."""
        while True:
            actor = self.actor_class.remote(self.jobs[w], self.files[w], self.backend, self.restarts[w])
            try:
                self.shipper.ship(actor, self.ray.get(actor.needs.remote()))
                break
            except self.lost:
                self._count_restart(w)
        self.actors[w] = actor
        self._feed(w)

    def _count_restart(self, w: int) -> None:
        self.restarts[w] += 1
        self.restarts_total += 1
        if self.restarts[w] > self.backend.max_restarts:
            raise WorkerLostError(f"eval worker {w} was lost {self.restarts[w]} times (backend max_restarts="
                                  f"{self.backend.max_restarts}); finished episodes are kept, run again to resume")

    def _feed(self, w: int) -> None:
        queued = sum(1 for worker, _ in self.pending.values() if worker == w)
        if not queued and not self.todo[w]:
            self._take_over(w)
            queued = sum(1 for worker, _ in self.pending.values() if worker == w)  # a restart feeds it
        while queued < IN_FLIGHT and self.todo[w]:
            index = self.todo[w].popleft()
            self.pending[self.actors[w].run.remote(index)] = (w, index)
            queued += 1

    def _take_over(self, w: int) -> None:
        """Idle worker ``w`` takes the back half of the largest queue left (see take_next).

        Only an idle actor is asked (its calls run in order, so the driver would otherwise
        wait for its episodes in flight). The driver's copy of its job and files grows too,
        so a new incarnation after a loss starts with everything it has taken over.
        """
        victim = max(range(len(self.todo)), key=lambda v: len(self.todo[v]))
        left = len(self.todo[victim])
        if victim == w or left == 0:
            return
        moved = [self.todo[victim].pop() for _ in range(left - left // 2)][::-1]
        episodes = [self.jobs[victim].resolve_episodes()[i] for i in moved]
        own = self.jobs[w].episodes or []
        scenes = Path(self.jobs[w].scenes_dir).resolve()
        held = {f.path for f in self.files[w]}
        files = tuple(self.described[p] for p in house_files(scenes, [ep.scene_id for ep in episodes])
                      if str(p) not in held)
        self.jobs[w] = dataclasses.replace(self.jobs[w], episodes=[*own, *episodes])
        self.files[w] = (*self.files[w], *files)
        self.todo[w].extend(range(len(own), len(own) + len(episodes)))
        try:
            self.shipper.ship(self.actors[w], self.ray.get(self.actors[w].adopt.remote(episodes, files)))
        except self.lost:
            self._restart(w)  # the new incarnation starts with the extended job and is fed from it

    def _restart(self, w: int) -> None:
        """Worker ``w`` is gone: requeue what it had not returned, in plan order, and replace it."""
        lost = sorted(i for ref, (worker, i) in list(self.pending.items()) if worker == w)
        self.pending = {ref: v for ref, v in self.pending.items() if v[0] != w}
        self.todo[w].extendleft(reversed(lost))
        try:
            self.ray.kill(self.actors[w], no_restart=True)
        except Exception:  # noqa: BLE001 - it is already gone
            pass
        self._count_restart(w)
        self._start(w)

    def records(self, video: VideoSpec | None) -> Iterator[dict[str, Any]]:
        for w in range(len(self.jobs)):
            self._start(w)
        while self.pending:
            (ref,), _ = self.ray.wait(list(self.pending), num_returns=1)
            w, index = self.pending.pop(ref)
            try:
                record, files = self.ray.get(ref)
            except self.lost:
                self.pending[ref] = (w, index)  # requeued with the others of this worker
                self._restart(w)
                continue
            except self.ray.exceptions.RayTaskError as err:
                raise RuntimeError(f"eval worker {w} failed on {episode_key(self.jobs[w].episodes[index])} "
                                   f"(finished episodes are kept):\n{err}") from None
            for name, data in files.items():
                atomic_write_bytes(video.out_dir / name, data)
            self._feed(w)
            yield record

    def close(self) -> None:
        """Close every actor; one with episodes still queued (a Ctrl-C, a scheduler's SIGTERM,
        an error elsewhere) is killed at once, as a local worker is: its close would wait
        behind episodes no one will read (a staged copy of its files stays on its node)."""
        busy = {w for w, _ in self.pending.values()}
        for w, actor in enumerate(self.actors):
            if actor is None:
                continue
            if w not in busy:
                try:
                    self.ray.get(actor.close.remote())
                except Exception:  # noqa: BLE001 - closing a lost actor
                    pass
            self.ray.kill(actor, no_restart=True)


def ray_records(jobs: list[WorkerJob], backend: Backend, cleanup: ExitStack) -> Iterator[dict[str, Any]]:
    """The jobs' records from Ray actors, as they finish (see the module docstring). The Ray
    session and the actors are closed by ``cleanup``, the caller's: an interrupt then reaches
    the caller, which says what it kept, before ``ray.shutdown``'s seconds, not after."""
    if not jobs:
        return iter(())
    ray = cleanup.enter_context(ray_session(backend))
    run = RayEvaluation(ray, jobs, backend)
    cleanup.callback(run.close)
    return run.records(jobs[0].video)
