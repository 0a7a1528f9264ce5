"""Which work unit goes to the pool when: rounds without a barrier, fixed by round numbers.

Stream s's share of round j acts with the learner as it was after ``max(0, j - L)``
rounds were learnt (a :class:`Snapshot`: version, weights, decision count), where L is
the learner's ``actor_lag_rounds``, and starts from the stream state its round j - 1
ended in. So a unit goes out as soon as both exist:

- L = 0: round j needs round j - 1 learnt, which needs every stream's round j - 1: each
  round waits for the slowest stream and for the learner (a barrier, as before).
- L = 1: round j needs only round j - 2 learnt. A stream that finishes its round starts
  the next at once, up to one round ahead of the slowest stream, and the learner learns
  round j - 1 while the streams collect round j; workers wait only for a stream two
  rounds behind.

Rounds are learnt in order, each with its streams' episodes in stream order, and what a
unit runs depends on its round number alone, never on when it ran: a run stays
deterministic, inline, in processes or on Ray. Units beyond the frame budget may run and
are dropped (at most one per stream at the end of a run); the random-goal share of a unit
(DrQ's ``seed_decisions``) comes from the snapshot's decision count, as the weights do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from objnav.train.episodes import StreamState
from objnav.train.learner import Learner
from objnav.train.workers import WorkerPool, WorkResult, WorkUnit


@dataclass
class Snapshot:
    """The learner after some rounds: acting weights (a frozen copy), their version, decisions."""

    version: int
    state: dict[str, Any]
    decisions: int


def frozen_state(state: dict[str, Any]) -> dict[str, Any]:
    """A copy of a policy state (``{network: state_dict}``) that later updates leave alone.

    A process pool's queue pickles a unit in a feeder thread, after ``submit`` returned,
    so the weights it carries must not change while the learner updates."""
    return {net: {k: v.detach().clone() for k, v in sd.items()} for net, sd in state.items()}


class RoundSchedule:
    """Hands out units as the module docstring says; holds results until their round is learnt.

    ``snapshots``: rounds learnt -> :class:`Snapshot` (those later units still need);
    ``rounds`` learnt so far; ``streams`` the stream states after the last learnt round.
    """

    def __init__(self, learner: Learner, lag: int, total_frames: int, streams: list[StreamState], rounds: int,
                 snapshots: dict[int, Snapshot]) -> None:
        self.learner, self.lag, self.total_frames = learner, lag, total_frames
        self.snapshots = dict(snapshots)
        self.next: list[tuple[int, StreamState]] = [(rounds, s) for s in streams]  # per stream: round, start
        self.running: dict[int, int] = {}  # stream -> round of its unit in the pool
        self.held: dict[tuple[int, int], WorkResult] = {}  # (round, stream) -> result not learnt yet

    def dispatch(self, pool: WorkerPool, frames_learnt: int) -> None:
        """Submit every stream's next unit whose snapshot exists, unless the budget ends the
        run before its round (the frames already known of earlier rounds reach it)."""
        for s, (j, state) in enumerate(self.next):
            if s in self.running:
                continue
            snap = self.snapshots.get(max(0, j - self.lag))
            if snap is None:
                continue
            known = frames_learnt + sum(res.frames for (r, _), res in self.held.items() if r < j)
            if known >= self.total_frames:
                continue
            settings = self.learner.round_settings(snap.decisions, len(self.next))[s]
            pool.submit(WorkUnit(stream=s, stream_state=state, policy_version=snap.version,
                                 policy_state=snap.state, **settings))
            self.running[s] = j

    def file(self, results: list[WorkResult]) -> None:
        """Keep finished units' results; their streams may start their next round."""
        for res in results:
            j = self.running.pop(res.stream)
            self.held[(j, res.stream)] = res
            self.next[res.stream] = (j + 1, res.stream_state)

    def complete(self, round_: int) -> bool:
        return all((round_, s) in self.held for s in range(len(self.next)))

    def take(self, round_: int) -> list[WorkResult]:
        """The round's results in stream order (removed from the schedule)."""
        return [self.held.pop((round_, s)) for s in range(len(self.next))]

    def learnt(self, rounds: int, snapshot: Snapshot) -> None:
        """``rounds`` are now learnt; ``snapshot`` is the learner after them. Snapshots no
        later unit can use are dropped (round ``rounds`` on needs ``rounds - lag`` on)."""
        self.snapshots[rounds] = snapshot
        self.snapshots = {k: v for k, v in self.snapshots.items() if k >= rounds - self.lag}
