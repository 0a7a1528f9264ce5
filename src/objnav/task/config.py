"""Settings of the ObjectNav task: episode limit, success protocol and noise.

The step, turn and success distance are the run's :class:`objnav.embodiment.Embodiment`.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_EPISODE_STEPS = 500
# "end": success when the episode ends within the success distance (the paper and SemExp).
# "stop": Habitat's stricter protocol, success additionally requires the STOP action.
SUCCESS_PROTOCOLS = ("end", "stop")


@dataclass
class TaskConfig:
    """ObjectNav protocol (SPEC section 1)."""

    max_episode_steps: int = MAX_EPISODE_STEPS
    success_protocol: str = "end"
    allow_sliding: bool = False

    def validate(self) -> None:
        if self.success_protocol not in SUCCESS_PROTOCOLS:
            raise ValueError(
                f"task.success_protocol must be one of {SUCCESS_PROTOCOLS}, got '{self.success_protocol}'"
            )
        if self.max_episode_steps <= 0:
            raise ValueError("task.max_episode_steps must be positive")
