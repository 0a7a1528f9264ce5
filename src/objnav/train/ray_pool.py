"""Training rollouts on Ray: :class:`RayPool`, a :class:`~objnav.train.workers.WorkerPool`.

One actor per worker (stream s on actor s mod W, as :class:`LocalProcessPool` places it),
each a :class:`~objnav.train.workers.RolloutWorker` with its own envs, mapper, planner and
CPU copy of the policy, holding only its streams' episodes and houses (shared folder or
object store, see :mod:`objnav.eval.backend`). Per round:

- the weights are put into the object store once (``ray.put``) and every unit carries
  the reference; an actor fetches them only when its version is older;
- ``finished`` returns the units done so far (``gather``: all, in submission order), their
  numpy arrays copied out of the object store, for the learner to copy into its replay.

A unit's result depends only on the unit (its stream state seeds every episode), so a
lost actor is replaced (a new incarnation seeded by worker and restart count) and its
units rerun with the same result: nothing reaches the learner before its result is
returned, so no episode is lost or learnt twice. Which weights a unit acts with is fixed
by the training loop, not by timing, which makes a run equal to one on the local backend,
bit for bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from objnav.errors import WorkerLostError
from objnav.eval.backend import Backend, DataFile, Shipper, WorkerData, check_capacity, cpu_copy, describe, \
    house_files, ray_session, worker_seed
from objnav.eval.ray_backend import lost_worker_errors
from objnav.eval.rollout import seed_everything
from objnav.train.workers import WORKER_THREADS, RolloutWorker, WorkerSpec, WorkResult, WorkUnit

KEPT_VERSIONS = 2  # weights kept in the object store: the newest and the one before


class RolloutActor:
    """A Ray actor around a :class:`RolloutWorker` whose weights arrive by reference."""

    def __init__(self, spec: WorkerSpec, files: tuple[DataFile, ...], backend: Backend, worker: int,
                 restarts: int) -> None:
        torch.set_num_threads(WORKER_THREADS)
        seed_everything(worker_seed(spec.cfg.seed, worker, restarts))
        self.spec, self.data = spec, WorkerData(files, backend.data)
        self.worker: RolloutWorker | None = None

    def needs(self) -> list[str]:
        return self.data.needs()

    def receive(self, path: str, data: bytes) -> None:
        self.data.receive(path, data)

    def run(self, work: WorkUnit, weights: list[Any]) -> WorkResult:
        """Run ``work``; ``weights`` = [reference to its version's policy state] (kept in a
        list so Ray does not fetch it unless this actor holds an older version)."""
        if self.worker is None:
            scenes = self.data.local(self.spec.scenes_dir)
            self.worker = RolloutWorker(dataclasses.replace(self.spec, scenes_dir=scenes))
        if work.policy_version != self.worker.version:
            import ray

            work = dataclasses.replace(work, policy_state=ray.get(weights[0]))
        return self.worker.run(work)

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
        self.data.close()


def worker_spec(spec: WorkerSpec, worker: int, workers: int) -> WorkerSpec:
    """``spec`` with only the episodes of this worker's streams (the others left empty)."""
    streams = [eps if s % workers == worker else [] for s, eps in enumerate(spec.stream_episodes)]
    return dataclasses.replace(spec, scenes_dir=Path(spec.scenes_dir).resolve(), stream_episodes=streams)


class RayPool:
    """Runs work units on Ray actors; see the module docstring."""

    def __init__(self, spec: WorkerSpec, workers: int, backend: Backend) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.backend = backend
        self.session = ray_session(backend)
        self.ray = self.session.__enter__()
        try:
            check_capacity(self.ray, workers, backend)
            self.actor_class = self.ray.remote(num_cpus=backend.worker_cpus)(RolloutActor)
            self.lost = lost_worker_errors(self.ray)
            self.shipper = Shipper(self.ray)
            self.specs = [worker_spec(spec, w, workers) for w in range(workers)]
            self.files = [describe(house_files(s.scenes_dir, [ep.scene_id for eps in s.stream_episodes for ep in eps]))
                          for s in self.specs]
            self.restarts = [0] * workers
            self.actors: list[Any] = [self._new_actor(w) for w in range(workers)]
            for w in range(workers):
                self._prepare(w)
        except BaseException:
            self.close()
            raise
        self.weights: dict[int, Any] = {}  # policy version -> object reference
        self.pending: list[tuple[WorkUnit, Any, Any]] = []  # (unit, weights, call)

    def _new_actor(self, w: int) -> Any:
        return self.actor_class.remote(self.specs[w], self.files[w], self.backend, w, self.restarts[w])

    def _prepare(self, w: int) -> None:
        """Give actor ``w`` its files, replacing it while it is lost."""
        while True:
            try:
                self.shipper.ship(self.actors[w], self.ray.get(self.actors[w].needs.remote()))
                return
            except self.lost:
                self._replace(w)

    def _replace(self, w: int) -> None:
        self.restarts[w] += 1
        if self.restarts[w] > self.backend.max_restarts:
            raise WorkerLostError(f"training worker {w} was lost {self.restarts[w]} times "
                                  f"(backend max_restarts={self.backend.max_restarts})")
        try:
            self.ray.kill(self.actors[w], no_restart=True)
        except Exception:  # noqa: BLE001 - it is already gone
            pass
        self.actors[w] = self._new_actor(w)

    def submit(self, work: WorkUnit) -> None:
        weights = self.weights.get(work.policy_version)
        if weights is None:
            if work.policy_state is None:
                raise RuntimeError(f"unit of policy version {work.policy_version} sent no weights")
            weights = self.ray.put(work.policy_state)
            # Units act with the newest version or the one before (drq.actor_lag_rounds).
            self.weights = {v: ref for v, ref in self.weights.items() if v > work.policy_version - KEPT_VERSIONS}
            self.weights[work.policy_version] = weights
        unit = dataclasses.replace(work, policy_state=None)
        self.pending.append((unit, weights, self._call(unit, weights)))

    def _call(self, unit: WorkUnit, weights: Any) -> Any:
        return self.actors[unit.stream % len(self.actors)].run.remote(unit, [weights])

    def finished(self, wait: bool) -> list[WorkResult]:
        if not self.pending:
            return []
        refs = [ref for _, _, ref in self.pending]
        ready, _ = self.ray.wait(refs, num_returns=1 if wait else len(refs), timeout=None if wait else 0)
        done: list[WorkResult] = []
        for ref in ready:
            # A lost actor's other units were resubmitted meanwhile: their old references go.
            unit = next((u for u, _, r in self.pending if r == ref), None)
            if unit is not None:
                result = self._result(unit, ref)
                if result is not None:
                    done.append(result)
        return done

    def gather(self) -> list[WorkResult]:
        results: list[WorkResult] = []
        while self.pending:
            unit, _, ref = self.pending[0]
            result = self._result(unit, ref)
            if result is not None:
                results.append(result)
        return results

    def _result(self, unit: WorkUnit, ref: Any) -> WorkResult | None:
        """The unit's result, taken out of ``pending``; None when its actor was lost (then
        that actor's pending units, this one included, run again in order on a new one)."""
        try:
            result = cpu_copy(self.ray.get(ref))
        except self.lost:
            w = unit.stream % len(self.actors)
            self._replace(w)
            self._prepare(w)
            self.pending = [(u, wt, self._call(u, wt) if u.stream % len(self.actors) == w else r)
                            for u, wt, r in self.pending]
            return None
        except self.ray.exceptions.RayTaskError as err:
            self.pending = []  # after an error the pool is not used again
            raise RuntimeError(f"training worker failed on stream {unit.stream}:\n{err}") from None
        except BaseException:
            self.pending = []
            raise
        self.pending = [p for p in self.pending if p[2] != ref]
        return result

    def close(self) -> None:
        actors = getattr(self, "actors", [])
        # Units no one will read: an actor running one is killed without waiting, as a local
        # worker is (a staged copy of its files stays on its node).
        busy = {unit.stream % len(actors) for unit, _, _ in getattr(self, "pending", [])} if actors else set()
        for w, actor in enumerate(actors):
            if w not in busy:
                try:
                    self.ray.get(actor.close.remote())
                except Exception:  # noqa: BLE001 - closing a lost actor
                    pass
            self.ray.kill(actor, no_restart=True)
        self.actors = []
        self.session.__exit__(None, None, None)
