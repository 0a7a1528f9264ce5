"""Settings of the Fast Marching local policy."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PlannerConfig:
    """Fast Marching planner over the obstacle channel (SPEC section 3)."""

    agent_radius_m: float = 0.18
    success_distance_m: float = 1.0

    def validate(self) -> None:
        if self.agent_radius_m <= 0:
            raise ValueError("planner.agent_radius_m must be positive")
