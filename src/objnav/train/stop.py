"""Stopping a training run on request: finish the round in progress, save, then stop.

A run's state is consistent only between rounds, so a Ctrl-C (SIGINT) or a batch
scheduler's SIGTERM that stopped it at once would lose every round since the last
periodic checkpoint (up to ``train.checkpoint_every_frames``: 20k frames, a quarter of an
hour at the cpu profile). Instead the first such signal asks :class:`TrainingLoop` to stop
after the round in progress: it is learnt and logged, ``last.pt`` is written, and the run
ends with :class:`RunStopped` (a ``KeyboardInterrupt``, so every caller treats it as one;
the command line exits with status 130). ``--resume`` then repeats the uninterrupted run
bit for bit. A second signal stops at once, as without this. Workers ignore both signals
(:func:`objnav.procs.leave_signals_to_parent`), so a Ctrl-C that reaches the whole
process group cannot cut a round short. A signal that was ignored when the run started
(a shell's background job ignores SIGINT) stays ignored.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RunStopped(KeyboardInterrupt):
    """A run that stopped on request after saving its last round."""


@dataclass
class StopRequest:
    """The name of the first stop signal received (None: none yet)."""

    signal_name: str | None = None


def _say(text: str) -> None:
    """Write to stderr from a signal handler (``print`` may be in the middle of a write)."""
    with contextlib.suppress(OSError, ValueError):
        os.write(sys.stderr.fileno(), text.encode() + b"\n")


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """While inside: the first SIGINT / SIGTERM sets the request, a second one raises
    ``KeyboardInterrupt``. The earlier handlers come back on exit. Outside the main thread,
    where Python cannot take signals, the request simply never comes."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum: int, frame: object) -> None:
        if request.signal_name is not None:
            raise KeyboardInterrupt
        request.signal_name = signal.Signals(signum).name
        _say(f"{request.signal_name}: stopping after the round in progress, then saving last.pt "
             "(send it again to stop at once, losing that round)")

    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    try:
        for s, old in previous.items():
            if old is not signal.SIG_IGN:
                signal.signal(s, handler)
        yield request
    finally:
        for s, old in previous.items():
            if old is not signal.SIG_IGN:
                signal.signal(s, old if old is not None else signal.SIG_DFL)
