"""What DrQ's and PPO's learners share: the counters they checkpoint, CPU copies of weights."""

from __future__ import annotations

from typing import Any


def cpu_state(state: dict[str, Any]) -> dict[str, Any]:
    """A state dict on the CPU (the same tensors when already there: no copy)."""
    return {k: v.cpu() if hasattr(v, "cpu") else v for k, v in state.items()}


class LearnerCounters:
    """``version`` (bumped whenever the acting weights change, so workers know to reload),
    ``updates`` and ``update_seconds``; saved beside the networks and restored on resume."""

    def __init__(self) -> None:
        self.version = 0
        self.updates = 0
        self.update_seconds = 0.0

    def count_update(self, updates: int, seconds: float) -> None:
        self.update_seconds += seconds
        self.updates += updates
        self.version += 1

    def extra_state(self) -> dict[str, Any]:
        return {"version": self.version, "updates": self.updates, "update_seconds": self.update_seconds}

    def load_counters(self, extra: dict[str, Any]) -> None:
        self.version, self.updates = int(extra["version"]), int(extra["updates"])
        self.update_seconds = float(extra["update_seconds"])
