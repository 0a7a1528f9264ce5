"""Settings of the ObjectNav task: episode limit, success protocol and noise.

The step, turn and success distance are the run's :class:`objnav.embodiment.Embodiment`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path

MAX_EPISODE_STEPS = 500
# Where the built-in dataset is built and read (:mod:`objnav.task.dataset`); here, in a module
# that imports nothing heavy, so the command line can name it in its help without the dataset code.
DEFAULT_DATASET_ROOT = Path("data/objnav_v2")
# Where a user episode's success is scored (:mod:`objnav.task.habitat_episodes`): around the goal
# instances, near Habitat's view points, or view points where the goals have them.
INSTANCES, VIEW_POINTS, AUTO = "instances", "view_points", "auto"
SUCCESS_REGIONS = (INSTANCES, VIEW_POINTS, AUTO)


class SuccessProtocol(enum.StrEnum):
    """When an episode that ends within the success distance counts as a success."""

    END = "end"  # whenever it ends there (the paper and SemExp)
    STOP = "stop"  # only when the agent called STOP there (Habitat's stricter protocol)


class DatasetSplit(enum.StrEnum):
    """The splits of the built-in dataset (:mod:`objnav.task.dataset`)."""

    TRAIN = "train"
    VAL = "val"
    TEST = "test"


@dataclass
class TaskConfig:
    """ObjectNav protocol (SPEC section 1)."""

    max_episode_steps: int = MAX_EPISODE_STEPS
    success_protocol: SuccessProtocol = SuccessProtocol.END
    allow_sliding: bool = False

    def validate(self) -> None:
        if self.max_episode_steps <= 0:
            raise ValueError("task.max_episode_steps must be positive")
