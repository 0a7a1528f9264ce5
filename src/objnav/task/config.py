"""Settings of the ObjectNav task: actions, episode limit and the success protocol."""

from __future__ import annotations

from dataclasses import dataclass

FORWARD_STEP_M = 0.25
TURN_ANGLE_DEG = 30.0
MAX_EPISODE_STEPS = 500
SUCCESS_DISTANCE_M = 1.0
# "end": success when the episode ends within the success distance (the paper and SemExp).
# "stop": Habitat's stricter protocol, success additionally requires the STOP action.
SUCCESS_PROTOCOLS = ("end", "stop")


@dataclass
class TaskConfig:
    """ObjectNav protocol (SPEC section 1)."""

    forward_step_m: float = FORWARD_STEP_M
    turn_angle_deg: float = TURN_ANGLE_DEG
    max_episode_steps: int = MAX_EPISODE_STEPS
    success_distance_m: float = SUCCESS_DISTANCE_M
    success_protocol: str = "end"
    allow_sliding: bool = False

    def validate(self) -> None:
        if self.success_protocol not in SUCCESS_PROTOCOLS:
            raise ValueError(
                f"task.success_protocol must be one of {SUCCESS_PROTOCOLS}, got '{self.success_protocol}'"
            )
        if self.max_episode_steps <= 0:
            raise ValueError("task.max_episode_steps must be positive")
