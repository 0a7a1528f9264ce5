"""Worker-process plumbing shared by evaluation and training: parent watch, error carriage.

Workers are spawned processes fed through queues. Two things must hold however the parent
ends: a worker whose parent is gone exits (after a ``kill -9`` of the parent nothing else
would end it: it blocks on its queue or keeps computing, holding its memory), and an
error a worker hits reaches the user as what it is: a :class:`~objnav.errors.UserError`
crosses the queue as the exception itself and is raised again in the parent, so the
command line prints the same one line as for an error in the parent; anything else (a
bug) crosses as its traceback text. A worker ignores SIGINT and SIGTERM: a terminal's
Ctrl-C and a batch scheduler's SIGTERM reach every process of the group, and the parent
decides what they mean (a training run finishes its round and saves, see
:mod:`objnav.train.stop`); a parent ends a worker it no longer needs with SIGKILL. A worker
is born with both signals blocked (:func:`start_worker`), so one that reaches it while it
still imports its modules (seconds, for torch) waits, and is dropped once the worker ignores
it, instead of killing the worker before it could.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import signal
import threading
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Protocol

from objnav.errors import UserError

PARENT_POLL_S = 1.0  # how often a worker looks for its parent
PARENT_GONE_EXIT = 3  # exit status of a worker that outlived its parent
USER_ERROR = "user_error"
BUG = "error"
PARENTS_SIGNALS = (signal.SIGINT, signal.SIGTERM)  # what the parent decides on, never a worker


class Startable(Protocol):
    def start(self) -> None: ...


def watch_parent(poll_s: float = PARENT_POLL_S) -> threading.Thread | None:
    """Exit this worker (at once, no clean-up: nobody is left to report to) once the process
    that started it is gone; a daemon thread, so it never blocks an ordinary exit.

    It waits on multiprocessing's parent sentinel (a pipe the parent holds open while it
    lives) and checks the parent's pid, not ``os.getppid()`` at start: a parent killed
    while this worker was still starting up is noticed too. None outside a worker.
    """
    parent = mp.parent_process()
    if parent is None:
        return None

    def watch() -> None:
        while parent.is_alive() and os.getppid() == parent.pid:
            parent.join(poll_s)
        os._exit(PARENT_GONE_EXIT)

    thread = threading.Thread(target=watch, name="objnav-parent-watch", daemon=True)
    thread.start()
    return thread


@contextmanager
def parents_signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM blocked in this thread for the block: what it starts is born with them
    blocked (a child inherits the mask of the thread that starts it, across fork and exec).

    This process still receives them: the kernel hands a process-directed signal to a thread
    that does not block it, and this thread takes any left pending once the mask is restored.
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, PARENTS_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextmanager
def signal_handlers_kept() -> Iterator[None]:
    """SIGINT's and SIGTERM's handlers in this process put back after the block as they were
    before it, for a library that installs its own: ``ray.init`` replaces SIGTERM's with one
    that exits at once (no word of what was kept, and Ray's agents left running), over the
    handler of the command that called it. Outside the main thread, where Python takes no
    signals and cannot set handlers, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in PARENTS_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            if handler is not None:  # None: set outside Python, which cannot put it back
                signal.signal(sig, handler)


def start_worker(proc: Startable) -> None:
    """Start ``proc`` with SIGINT and SIGTERM blocked in it from its first instruction, so that
    they wait through its start-up until it runs :func:`leave_signals_to_parent`."""
    with parents_signals_blocked():
        proc.start()


def leave_signals_to_parent() -> None:
    """Ignore SIGINT and SIGTERM in this worker, so that only its parent reacts to them, then
    unblock them (:func:`start_worker` blocked them): one that came meanwhile is dropped."""
    for sig in PARENTS_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, PARENTS_SIGNALS)


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """While inside, a SIGTERM raises ``KeyboardInterrupt`` as a Ctrl-C does, so a batch
    scheduler's stop runs the same clean-up and message as a terminal's (a process killed by
    SIGTERM's default action would say nothing). Only over SIGTERM's default action: one
    ignored stays ignored, and one already handled keeps its handler (a training run's
    periodic evaluation: the trainer's stop after the round, :mod:`objnav.train.stop`, must
    hold through it). Outside the main thread, where Python takes no signals, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is not signal.SIG_DFL:
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def error_report(err: BaseException) -> tuple[str, Any]:
    """What a worker sends for ``err``: ``(USER_ERROR, the exception)`` or ``(BUG, traceback text)``."""
    if isinstance(err, UserError):
        try:
            pickle.loads(pickle.dumps(err))
            return USER_ERROR, err
        except Exception:  # noqa: BLE001 - an unpicklable field: send the line itself
            return USER_ERROR, UserError(err.line(), file=err.file, field=err.field)
    return BUG, "".join(traceback.format_exception(err))


def raise_report(kind: str, payload: Any, who: str) -> None:
    """Raise what :func:`error_report` sent, in the parent (``who``: "eval worker 1")."""
    if kind == USER_ERROR and isinstance(payload, UserError):
        raise payload
    raise RuntimeError(f"{who} failed:\n{payload}")
