"""Evaluation in spawned worker processes on this machine, sharing one queue of episodes.

Each worker starts on one contiguous share of the plan (few houses each) and, once its
share is empty, takes the back half of the largest share left (:func:`objnav.eval.plan.take_next`
on a locked shared array). Before, each worker ran a fixed share, and the 1000-episode val
evaluations ended with one worker idle for 3-12 minutes (the larger houses come last). The
records do not change: every episode's seed and agent come from its identity alone.

Workers are spawned, not forked: Embree scenes and torch threads do not survive a fork well.
"""

from __future__ import annotations

import multiprocessing as mp
import queue as queue_mod
from pathlib import Path
from typing import Any, Iterator, Sequence

from objnav.errors import WorkerLostError
from objnav.eval.rollout import WorkerJob, worker_main
from objnav.procs import raise_report, start_worker

POLL_SECONDS = 1.0  # how often the parent checks that its workers are alive
START_METHOD = "spawn"
BOUND_TYPECODE = "q"  # plan positions, signed 64-bit


def spawned_records(jobs: list[WorkerJob], log_path: Path,
                    bounds: Sequence[int] | None = None) -> Iterator[dict[str, Any]]:
    """Records from one spawned process per job, as they finish.

    With ``bounds`` (``[next, end)`` per job, flattened, as :func:`objnav.eval.plan.share_bounds`
    makes them) every job holds all the workers' episodes and the workers take positions from
    the shared bounds; without, each runs its own job's episodes. A worker's error stops the
    run with its text (a user error as itself); a worker that dies is a
    :class:`WorkerLostError` naming the log.
    """
    ctx = mp.get_context(START_METHOD)
    board = None if bounds is None else ctx.Array(BOUND_TYPECODE, list(bounds), lock=True)
    messages: Any = ctx.Queue()
    inboxes = [ctx.Queue() for _ in jobs]
    procs = [ctx.Process(target=worker_main, args=(job.worker_id, inbox, messages, board), daemon=True,
                         name=f"objnav-eval-{job.worker_id}") for job, inbox in zip(jobs, inboxes)]
    started: list[Any] = []
    finished: set[int] = set()
    try:
        for p, inbox, job in zip(procs, inboxes, jobs):
            inbox.cancel_join_thread()  # a worker that died before reading its job must not block our exit
            start_worker(p)
            started.append(p)
            inbox.put(job)
        while len(finished) < len(procs):
            try:
                kind, wid, payload = messages.get(timeout=POLL_SECONDS)
            except queue_mod.Empty:
                dead = [i for i, p in enumerate(procs) if i not in finished and not p.is_alive()]
                if dead:
                    raise WorkerLostError(
                        f"{log_path}: eval worker {dead[0]} died (exit code {procs[dead[0]].exitcode}) without "
                        "reporting; the finished episodes are kept, rerun the same command to resume (a script "
                        "that calls evaluate with workers > 1 needs an `if __name__ == \"__main__\":` guard)",
                        file=log_path)
                continue
            if kind == "episode":
                yield payload
            elif kind == "done":
                finished.add(wid)
            else:
                raise_report(kind, payload, f"eval worker {wid} (finished episodes are kept)")
    finally:
        for p in started:
            if p.is_alive():
                p.kill()  # workers ignore SIGTERM (objnav.procs.leave_signals_to_parent)
            p.join()
        for q in (messages, *inboxes):
            q.close()
