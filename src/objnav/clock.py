"""Time a process was stopped, so that rates read from its logs leave it out.

A run paused with SIGSTOP to its process group (``kill -STOP -- -PGID``: to free the cores
for a while) or with a terminal's Ctrl-Z stops while the monotonic clock goes on, so a
training run's ``wall_s`` grows by the pause and the frames/s that a status line or a
report derives from it falls. (A machine's own suspend stops Linux's monotonic clock too,
so it never reaches ``wall_s``.) No clock of the process stops with it (CPU time does, but
it also stops whenever the process waits for its workers), so a heartbeat thread looks at
the clock every ``tick_s`` and counts a gap of more than ``gap_s`` between two looks as a
stop, less the tick it meant to sleep (so a stop reads up to one tick short). Python
threads wake within milliseconds of their time even on a loaded machine (the interpreter
hands the GIL over every 5 ms between bytecodes, and torch and numpy release it in their
long calls), so a gap of seconds is a stop; a stop shorter than ``gap_s`` goes uncounted,
which a rate does not notice. A :class:`Span` times an interval with a watch and clamps
the stop it subtracts to the interval, so a rare misreading cannot make a time negative.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from types import TracebackType

HEARTBEAT_TICK_S = 0.5  # how often the watch looks at the clock
STOP_GAP_S = 5.0  # a longer gap between two looks is a stop, not a late wake


class StopWatch:
    """Seconds this process has been stopped since :meth:`start` (``stopped_s``).

    Use as a context manager around the work it watches; ``stopped_s`` may be read from
    any thread at any time, and counts a stop in progress, or one the heartbeat has not
    looked at yet, as soon as the reading thread runs again.
    """

    def __init__(self, tick_s: float = HEARTBEAT_TICK_S, gap_s: float = STOP_GAP_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not 0 < tick_s < gap_s:
            raise ValueError(f"StopWatch needs 0 < tick_s < gap_s (got tick_s={tick_s}, gap_s={gap_s})")
        self.tick_s, self.gap_s, self.clock = tick_s, gap_s, clock
        self._lock = threading.Lock()
        self._counted = 0.0  # stops the heartbeat has seen
        self._last = clock()  # when the heartbeat last looked
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def _stop_since(self, last: float, now: float) -> float:
        """The stop between two looks at ``last`` and ``now`` (0 for an ordinary gap)."""
        gap = now - last
        return gap - self.tick_s if gap > self.gap_s else 0.0

    def look(self) -> None:
        """One heartbeat: count the gap since the last look if it was a stop."""
        with self._lock:
            now = self.clock()
            self._counted += self._stop_since(self._last, now)
            self._last = now

    @property
    def stopped_s(self) -> float:
        with self._lock:
            if self._done.is_set():  # closed: what it counted while it watched
                return self._counted
            return self._counted + self._stop_since(self._last, self.clock())

    def _beat(self) -> None:
        while not self._done.wait(self.tick_s):
            self.look()

    def start(self) -> StopWatch:
        if self._done.is_set():
            raise RuntimeError("a closed StopWatch does not start again: make a new one")
        if self._thread is None:
            self.look()  # a watch made earlier counts from now
            self._counted = 0.0
            self._thread = threading.Thread(target=self._beat, name="objnav-stopwatch", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop watching; ``stopped_s`` keeps what was counted until now."""
        if self._done.is_set():
            return
        self.look()
        self._done.set()
        if self._thread is not None:
            self._thread.join()

    def __enter__(self) -> StopWatch:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class Span:
    """An interval timed from its making, and how much of it ``watch`` saw the process stopped.

    Without a watch nothing counts as stopped. Every time this project reports as running
    time (a training round, a DrQ or PPO update, a training or evaluation episode) is a span
    read against the watch of the process it runs in.
    """

    def __init__(self, watch: StopWatch | None = None) -> None:
        self.watch = watch
        self.start = time.perf_counter()
        self.stopped_at_start = self._stopped()

    def _stopped(self) -> float:
        return 0.0 if self.watch is None else self.watch.stopped_s

    def read(self) -> tuple[float, float]:
        """(wall seconds so far, seconds of them stopped): the second within [0, the first]."""
        wall = time.perf_counter() - self.start
        return wall, min(max(self._stopped() - self.stopped_at_start, 0.0), wall)

    def running_s(self) -> float:
        """Wall seconds so far less the stops in them."""
        wall, stopped = self.read()
        return wall - stopped
