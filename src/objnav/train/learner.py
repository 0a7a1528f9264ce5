"""What DrQ's and PPO's learners share: the :class:`Learner` protocol the training loop
drives, the counters they checkpoint, CPU copies of weights."""

from __future__ import annotations

from typing import Any, Protocol

from objnav.agents.replay import ReplayBuffer
from objnav.clock import Span, StopWatch
from objnav.train.rollout import EpisodeRollout


class Learner(Protocol):
    """What :class:`objnav.train.loop.TrainingLoop` needs of a learner (DrQ's, PPO's).

    ``replay``: the learner's replay buffer, checkpointed beside it (None: it learns from
    each round's episodes only). ``version`` changes whenever the acting weights do.
    """

    kind: str
    replay: ReplayBuffer | None
    actor_lag_rounds: int  # 0: each round acts with the latest weights; 1: one round older (see the loop)
    version: int
    updates: int
    update_seconds: float  # running time of the updates: stops of the process left out
    watch: StopWatch | None  # set by the training loop while it runs

    def round_settings(self, decisions_done: int, streams: int) -> list[dict[str, Any]]:
        """Per stream, the work unit's settings (min_decisions, min_frames, random_decisions, sample)."""
        ...

    def policy_state(self) -> dict[str, Any]:
        """The acting weights on the CPU."""
        ...

    def learn(self, episodes: list[EpisodeRollout], decisions_before: int) -> dict[str, float]:
        """Learn from a round's episodes; metrics for metrics.csv."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def extra_state(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any], extra: dict[str, Any]) -> None: ...


def cpu_state(state: dict[str, Any]) -> dict[str, Any]:
    """A state dict on the CPU (the same tensors when already there: no copy)."""
    return {k: v.cpu() if hasattr(v, "cpu") else v for k, v in state.items()}


class LearnerCounters:
    """``version`` (bumped whenever the acting weights change, so workers know to reload),
    ``updates`` and ``update_seconds``; saved beside the networks and restored on resume.
    An update times itself with :meth:`update_span`, which leaves out the stops ``watch``
    sees (the training loop's, while it runs)."""

    def __init__(self) -> None:
        self.version = 0
        self.updates = 0
        self.update_seconds = 0.0
        self.watch: StopWatch | None = None

    def update_span(self) -> Span:
        return Span(self.watch)

    def count_update(self, updates: int, span: Span) -> None:
        self.update_seconds += span.running_s()
        self.updates += updates
        self.version += 1

    def extra_state(self) -> dict[str, Any]:
        return {"version": self.version, "updates": self.updates, "update_seconds": self.update_seconds}

    def load_counters(self, extra: dict[str, Any]) -> None:
        self.version, self.updates = int(extra["version"]), int(extra["updates"])
        self.update_seconds = float(extra["update_seconds"])
