"""What :func:`objnav.task.dataset.dataset_stats` says of a built split, as typed values.

The README's dataset table and ``objnav data stats --json`` are made from these;
``as_dict`` gives the JSON layout (keys in this order) that command has always printed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

STATS_DIGITS = 3  # decimals of the stats' numbers (the README table shows fewer)


def _rounded(value: float) -> float:
    return round(float(value), STATS_DIGITS)


@dataclass(frozen=True)
class ValueSpread:
    """Min, median, mean and max of one quantity over a split (NaN for none at all)."""

    min: float
    median: float
    mean: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float]) -> "ValueSpread":
        """The spread of ``values``, each figure rounded to :data:`STATS_DIGITS` decimals."""
        a = np.asarray(values, dtype=np.float64)
        if len(a) == 0:
            return cls(float("nan"), float("nan"), float("nan"), float("nan"))
        return cls(_rounded(a.min()), _rounded(np.median(a)), _rounded(a.mean()), _rounded(a.max()))

    def as_dict(self) -> dict[str, float]:
        return {"min": self.min, "median": self.median, "mean": self.mean, "max": self.max}


@dataclass(frozen=True)
class SplitStats:
    """One built split: sizes, house layouts, object counts and episode distances."""

    houses: int
    episodes: int
    rooms_per_house: ValueSpread
    navigable_area_m2: ValueSpread
    objects_per_room: ValueSpread
    goal_object_share: float  # share of all objects that are goal objects
    objects_per_category: Mapping[str, int]  # every category, goals then distractors, then any other
    episodes_per_category: Mapping[str, int]  # goal category -> episodes
    start_geodesic_m: ValueSpread
    max_start_to_target_m: float  # the farthest target corner from a start: what sizes the global map
    share_ratio_ge_1_05: float  # episodes with geodesic / Euclidean >= sampling.RATIO_THRESHOLD

    def as_dict(self) -> dict[str, Any]:
        """The JSON layout of ``objnav data stats --json`` (key order included)."""
        return {
            "houses": self.houses,
            "episodes": self.episodes,
            "rooms_per_house": self.rooms_per_house.as_dict(),
            "navigable_area_m2": self.navigable_area_m2.as_dict(),
            "objects_per_room": self.objects_per_room.as_dict(),
            "goal_object_share": self.goal_object_share,
            "objects_per_category": dict(self.objects_per_category),
            "episodes_per_category": dict(self.episodes_per_category),
            "start_geodesic_m": self.start_geodesic_m.as_dict(),
            "max_start_to_target_m": self.max_start_to_target_m,
            "share_ratio_ge_1_05": self.share_ratio_ge_1_05,
        }
