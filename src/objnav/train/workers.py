"""Where training episodes run: a small worker-pool interface and two local backends.

A *work unit* says "run these policy weights on stream s, whole episodes until at least
N decisions, the first k of them with random goals, sampling (training) or not", and
carries the stream's episode position (:class:`~objnav.train.episodes.StreamState`). Its
*result* is the episodes' transitions and stats, the advanced stream state, the frames
simulated and the time taken. Units hold only picklable values, and a worker holds no
state that changes results (each episode is seeded from its stream draw), so

- :class:`InlinePool` runs units in this process one after the other (tests, one core);
- :class:`LocalProcessPool` runs them in W spawned processes (``train.processes``, by
  default one per stream), each with one torch thread (SPEC section 7); a unit goes to a
  free process, preferring one that ran its stream before (its houses are loaded there),
  and waits in the pool while every process is busy;

and both give the same results, bit for bit. Another backend only has to implement
:class:`WorkerPool`'s four methods: :class:`objnav.train.ray_pool.RayPool` runs the units
on Ray actors (``--backend ray``), with the same results too.
"""

from __future__ import annotations

import collections
import dataclasses
import io
import multiprocessing as mp
import queue as queue_mod
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import torch

from objnav.agents.learned import build_policy
from objnav.clock import Span, StopWatch
from objnav.sim.gltf_labels import UnknownCategoryWarning
from objnav.sim.scene_source import DEFAULT_SETTINGS, SceneSettings
from objnav.task.habitat_episodes import INSTANCES
from objnav.errors import WorkerLostError
from objnav.eval.backend import LOCAL, Backend
from objnav.eval.rollout import global_rng_state, set_global_rng_state
from objnav.procs import error_report, leave_signals_to_parent, raise_report, start_worker, watch_parent
from objnav.task.episodes import Episode
from objnav.train.config import Config
from objnav.train.episodes import StreamState
from objnav.train.rollout import EpisodeRollout, run_training_episode

START_METHOD = "spawn"  # Embree scenes and torch threads do not survive a fork well
WORKER_THREADS = 1
POLL_SECONDS = 1.0  # how often a blocking wait for results checks that the workers are alive
JOIN_SECONDS = 10.0
CACHED_HOUSES_MIN = 1


@dataclass
class WorkerSpec:
    """What every worker is built from (picklable): the run's config and the streams' episodes."""

    cfg: Config
    kind: str
    in_channels: int
    scenes_dir: Path
    stream_episodes: list[list[Episode]]
    scene_settings: SceneSettings = DEFAULT_SETTINGS  # how a user's scenes folder is read
    success_region: str = INSTANCES


@dataclass
class WorkUnit:
    """Run ``policy_state`` (version ``policy_version``; None: the weights of that version,
    already loaded) on ``stream`` for whole episodes until ``min_decisions`` decisions and
    ``min_frames`` frames."""

    stream: int
    stream_state: StreamState
    policy_version: int
    policy_state: dict[str, Any] | bytes | None  # bytes: weights_by_value's, on a process queue
    min_decisions: int = 1
    min_frames: int = 0
    random_decisions: int = 0
    sample: bool = True


@dataclass
class WorkResult:
    stream: int
    episodes: list[EpisodeRollout]
    stream_state: StreamState
    frames: int
    seconds: float  # running time: stops of the worker's process left out
    cpu_seconds: float
    decisions: int = field(default=0)


class WorkerPool(Protocol):
    """Runs work units somewhere.

    ``finished(wait)`` returns the results of the units that finished since the last call,
    in any order (the training loop files them by stream), so a stream can get its next
    unit while another still runs; with ``wait`` it blocks until at least one is in (if
    any unit is pending). ``gather`` waits for all and returns them in submission order.
    """

    def submit(self, work: WorkUnit) -> None: ...

    def finished(self, wait: bool) -> list[WorkResult]: ...

    def gather(self) -> list[WorkResult]: ...

    def close(self) -> None: ...


class RolloutWorker:
    """Runs work units: one env per stream it has seen, one policy network, fresh agents.
    Its stop watch, for its life, leaves stops of its process out of the seconds it reports."""

    def __init__(self, spec: WorkerSpec) -> None:
        self.spec = spec
        self.policy = build_policy(spec.kind, spec.cfg, spec.in_channels)
        self.version = -1
        self.envs: dict[int, Any] = {}
        self.watch = StopWatch().start()  # last: nothing above can fail and leave its thread running

    def _env(self, stream: int) -> Any:
        if stream not in self.envs:
            from objnav.task.env import ObjectNavEnv

            episodes = self.spec.stream_episodes[stream]
            houses = max(CACHED_HOUSES_MIN, len({ep.scene_id for ep in episodes}))
            self.envs[stream] = ObjectNavEnv(episodes, self.spec.scenes_dir, sim_cfg=self.spec.cfg.sim,
                                             task_cfg=self.spec.cfg.task, body=self.spec.cfg.embodiment,
                                             robot_cfg=self.spec.cfg.robot, max_cached_houses=houses,
                                             scene_settings=self.spec.scene_settings,
                                             success_region=self.spec.success_region)
        return self.envs[stream]

    def run(self, work: WorkUnit) -> WorkResult:
        from objnav.agents.registry import modular_agent

        span, cpu = Span(self.watch), time.process_time()
        if work.policy_state is not None and work.policy_version != self.version:
            self.policy.load_policy_state(work.policy_state)
            self.version = work.policy_version
        elif work.policy_version != self.version:
            raise RuntimeError(f"worker holds policy version {self.version}, "
                               f"unit {work.policy_version} sent no weights")
        env = self._env(work.stream)
        state = dataclasses.replace(work.stream_state, order=list(work.stream_state.order),
                                    rng=dict(work.stream_state.rng))
        episodes: list[EpisodeRollout] = []
        decisions, frames, random_left = 0, 0, work.random_decisions
        while decisions < work.min_decisions or frames < work.min_frames:
            index, seed = state.next_episode()
            agent = modular_agent(self.spec.cfg, self.policy)
            episode = run_training_episode(env, index, seed, agent, self.policy, self.spec.cfg.train,
                                           work.sample, random_left, self.watch)
            random_left = max(0, random_left - episode.num_decisions)
            decisions += episode.num_decisions
            frames += episode.stats.steps
            episodes.append(episode)
        return WorkResult(work.stream, episodes, state, frames, span.running_s(),
                          time.process_time() - cpu, decisions)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs.clear()
        self.watch.close()


class InlinePool:
    """Runs units in this process at ``gather`` (one torch thread while doing so)."""

    def __init__(self, spec: WorkerSpec) -> None:
        self.worker = RolloutWorker(spec)
        self.pending: list[WorkUnit] = []

    def submit(self, work: WorkUnit) -> None:
        self.pending.append(work)

    def finished(self, wait: bool) -> list[WorkResult]:
        """With ``wait``, runs the oldest pending unit (nothing runs in the background)."""
        if not wait or not self.pending:
            return []
        return [self._run(self.pending.pop(0))]

    def gather(self) -> list[WorkResult]:
        try:
            return [self._run(work) for work in self.pending]
        finally:
            self.pending = []

    def _run(self, work: WorkUnit) -> WorkResult:
        """One unit, leaving this process's thread count and global generators as they were
        (its episodes seed those afresh, as a worker process's do), so a run's checkpoint holds
        the same learner state whichever pool ran its episodes."""
        threads, rng = torch.get_num_threads(), global_rng_state()
        torch.set_num_threads(WORKER_THREADS)
        try:
            return self.worker.run(work)
        finally:
            torch.set_num_threads(threads)
            set_global_rng_state(rng)

    def close(self) -> None:
        self.worker.close()


def weights_by_value(state: dict[str, Any] | None) -> bytes | None:
    """``state`` as ``torch.save`` bytes, so the weights cross a process queue by value.

    A tensor put on a multiprocessing queue goes by shared memory: the receiver fetches its
    file descriptor from the sender's resource-sharer thread, and a worker killed while it
    does so (a stop signal's close) leaves a ConnectionResetError traceback in the log.
    """
    if state is None:
        return None
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def weights_from_value(work: WorkUnit) -> WorkUnit:
    """``work`` with its :func:`weights_by_value` bytes loaded back into tensors (same bits)."""
    if not isinstance(work.policy_state, bytes):
        return work
    state = torch.load(io.BytesIO(work.policy_state), map_location="cpu", weights_only=True)
    return dataclasses.replace(work, policy_state=state)


def _worker_main(tasks: Any, results: Any) -> None:
    """Spawned process: the :class:`WorkerSpec` first, then units from ``tasks`` until None;
    errors go back as :func:`objnav.procs.error_report` makes them. It exits by itself once
    its parent is gone (it would otherwise wait on ``tasks`` forever, holding its houses and
    network)."""
    watch_parent()
    leave_signals_to_parent()
    warnings.simplefilter("ignore", UnknownCategoryWarning)  # the trainer reported them when checking
    torch.set_num_threads(WORKER_THREADS)
    worker = None
    index = -1
    try:
        worker = RolloutWorker(tasks.get())
        while True:
            message = tasks.get()
            if message is None:
                break
            index, work = message
            results.put(("ok", index, worker.run(weights_from_value(work))))
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which raises
        kind, payload = error_report(err)
        results.put((kind, index, payload))
    finally:
        if worker is not None:
            worker.close()


class LocalProcessPool:
    """W spawned processes taking units as they come free; weights go to a process only
    when they changed there.

    With fewer processes than streams a unit may wait here for a free process (the
    backlog, handed out in submission order); which process runs it never changes its
    result, only where its stream's houses get loaded.
    """

    def __init__(self, spec: WorkerSpec, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        ctx = mp.get_context(START_METHOD)
        self.results: Any = ctx.Queue()
        self.tasks: list[Any] = [ctx.Queue() for _ in range(workers)]
        self.procs = [ctx.Process(target=_worker_main, args=(self.tasks[w], self.results), daemon=True,
                                  name=f"objnav-train-{w}") for w in range(workers)]
        for w, proc in enumerate(self.procs):
            # The spec (every stream's episodes: megabytes) goes through the queue's feeder
            # thread, not the start-up pipe: multiprocessing writes that pipe from this thread
            # and waits for the child to read it all, forever if the child dies meanwhile.
            self.tasks[w].cancel_join_thread()  # nor may a dead worker's queue block our exit
            start_worker(proc)
            self.tasks[w].put(spec)
        self.sent_version = [-1] * workers
        self.encoded: tuple[int, bytes | None] = (-1, None)  # the last version's weights, as sent
        self.streams_seen: list[set[int]] = [set() for _ in range(workers)]
        self.pending: dict[int, int] = {}  # unit index -> process running it
        self.backlog: collections.deque[tuple[int, WorkUnit]] = collections.deque()  # waiting for a process
        self.count = 0

    def submit(self, work: WorkUnit) -> None:
        self.backlog.append((self.count, work))
        self.count += 1
        self._hand_out()

    def _hand_out(self) -> None:
        """Give waiting units to free processes, each to one that ran its stream if one is free."""
        while self.backlog:
            free = [w for w in range(len(self.procs)) if w not in self.pending.values()]
            if not free:
                return
            index, work = self.backlog.popleft()
            w = next((w for w in free if work.stream in self.streams_seen[w]), free[0])
            if work.policy_version == self.sent_version[w]:
                work = dataclasses.replace(work, policy_state=None)
            else:
                self.sent_version[w] = work.policy_version
                if self.encoded[0] != work.policy_version:  # once per version, whichever process
                    self.encoded = (work.policy_version, weights_by_value(work.policy_state))
                work = dataclasses.replace(work, policy_state=self.encoded[1])
            self.streams_seen[w].add(work.stream)
            self.tasks[w].put((index, work))
            self.pending[index] = w

    def finished(self, wait: bool) -> list[WorkResult]:
        return [result for _, result in self._collect(wait, every=False)]

    def gather(self) -> list[WorkResult]:
        return [result for _, result in sorted(self._collect(True, every=True), key=lambda item: item[0])]

    def _collect(self, wait: bool, every: bool) -> list[tuple[int, WorkResult]]:
        """(unit index, result) of the units done: all pending ones (``every``), or those
        already in (at least one with ``wait``). After an error the pool is not used again."""
        done: list[tuple[int, WorkResult]] = []
        try:
            while self.pending or self.backlog:
                block = (every or (wait and not done))
                try:
                    kind, index, payload = self.results.get(timeout=POLL_SECONDS) if block \
                        else self.results.get_nowait()
                except queue_mod.Empty:
                    if not block:
                        break
                    dead = [w for w in set(self.pending.values()) if not self.procs[w].is_alive()]
                    if dead:
                        raise WorkerLostError(f"training worker {dead[0]} died (exit code "
                                              f"{self.procs[dead[0]].exitcode}) without reporting")
                    continue
                if kind != "ok":
                    raise_report(kind, payload, f"training worker, unit {index}")
                del self.pending[index]
                done.append((index, payload))
                self._hand_out()
        except BaseException:
            self.pending, self.backlog = {}, collections.deque()
            raise
        return done

    def close(self) -> None:
        busy = set(self.pending.values())  # units no one will read: do not wait for them
        for q in self.tasks:
            try:
                q.put(None)
            except (OSError, ValueError):
                pass
        for w, proc in enumerate(self.procs):  # SIGKILL: workers ignore SIGTERM (objnav.procs)
            if w in busy:
                proc.kill()
            proc.join(JOIN_SECONDS)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for q in (*self.tasks, self.results):
            q.close()


def make_pool(spec: WorkerSpec, use_processes: bool, backend: Backend = LOCAL, processes: int = 0) -> WorkerPool:
    """The pool ``train.pool`` asks for: ``processes`` worker processes (0: one per stream),
    or inline; with the Ray backend that many Ray actors (stream s on actor s mod W)."""
    count = processes or len(spec.stream_episodes)
    if backend.is_ray:
        from objnav.train.ray_pool import RayPool

        return RayPool(spec, count, backend)
    if use_processes:
        return LocalProcessPool(spec, count)
    return InlinePool(spec)
