"""Worker-process plumbing shared by evaluation and training: parent watch, error carriage.

Workers are spawned processes fed through queues. Two things must hold however the parent
ends: a worker whose parent is gone exits (after a ``kill -9`` of the parent nothing else
would end it: it blocks on its queue or keeps computing, holding its memory), and an
error a worker hits reaches the user as what it is: a :class:`~objnav.errors.UserError`
crosses the queue as the exception itself and is raised again in the parent, so the
command line prints the same one line as for an error in the parent; anything else (a
bug) crosses as its traceback text.
"""

from __future__ import annotations

import os
import pickle
import threading
import traceback
from typing import Any

from objnav.errors import UserError

PARENT_POLL_S = 1.0  # how often a worker looks for its parent
PARENT_GONE_EXIT = 3  # exit status of a worker that outlived its parent
USER_ERROR = "user_error"
BUG = "error"


def watch_parent(poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Exit this process (at once, no clean-up: nobody is left to report to) once the
    process that started it is gone; a daemon thread, so it never blocks an ordinary exit."""
    parent = os.getppid()

    def watch() -> None:
        stop = threading.Event()
        while not stop.wait(poll_s):
            if os.getppid() != parent:  # re-parented: the parent died
                os._exit(PARENT_GONE_EXIT)

    thread = threading.Thread(target=watch, name="objnav-parent-watch", daemon=True)
    thread.start()
    return thread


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
