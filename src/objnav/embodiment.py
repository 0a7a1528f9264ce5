"""The agent's body and action geometry, set once (config section ``embodiment``).

The simulator builds its navigable grid and camera from these numbers, the task moves the
agent and judges success with them, the mapper bins obstacles in the same height band, the
planner dilates by the same radius and stops inside the same success distance, and the
modular agent decides every ``decision_interval`` steps. Every stage takes them from here,
so no two stages can disagree (there is no copy to keep in step).
"""

from __future__ import annotations

from dataclasses import dataclass

AGENT_RADIUS_M = 0.18
AGENT_HEIGHT_M = 0.88
CAMERA_HEIGHT_M = 0.88
# Obstacles are geometry between floor + this clearance and the agent's height (the
# simulator's navigable grid and the mapper's obstacle channel alike).
OBSTACLE_MIN_HEIGHT_M = 0.1
FORWARD_STEP_M = 0.25
TURN_ANGLE_DEG = 30.0
SUCCESS_DISTANCE_M = 1.0
# Paper and SemExp: a new long-term goal every 25 steps.
DECISION_INTERVAL_STEPS = 25


@dataclass
class Embodiment:
    """Body, actions and success radius (SPEC section 1); defaults are the paper's.

    ``agent_height_m`` is also the top of the obstacle band, ``obstacle_min_height_m`` its
    bottom (floor clearance): what lies in the band blocks the agent.
    """

    agent_radius_m: float = AGENT_RADIUS_M
    agent_height_m: float = AGENT_HEIGHT_M
    camera_height_m: float = CAMERA_HEIGHT_M
    obstacle_min_height_m: float = OBSTACLE_MIN_HEIGHT_M
    forward_step_m: float = FORWARD_STEP_M
    turn_angle_deg: float = TURN_ANGLE_DEG
    success_distance_m: float = SUCCESS_DISTANCE_M
    decision_interval: int = DECISION_INTERVAL_STEPS

    def validate(self) -> None:
        for name in ("agent_radius_m", "agent_height_m", "camera_height_m", "forward_step_m", "turn_angle_deg",
                     "success_distance_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"embodiment.{name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.obstacle_min_height_m < self.agent_height_m:
            raise ValueError("embodiment.obstacle_min_height_m must be >= 0 and below embodiment.agent_height_m")
        if self.decision_interval < 1:
            raise ValueError(f"embodiment.decision_interval must be >= 1, got {self.decision_interval}")

    @property
    def obstacle_band_m(self) -> tuple[float, float]:
        """(lowest, highest) height above the floor of what counts as an obstacle."""
        return self.obstacle_min_height_m, self.agent_height_m
