"""The segmenter interface and the ground-truth segmenter.

A segmenter turns one :class:`~objnav.types.Observations` into per-goal-category channels
(C, H, W): masks (bool) or scores in [0, 1] (float32), channel c = goal index c. The mapper
consumes exactly these channels, so the oracle below, a segmenter trained on simulator
renders and a Mask R-CNN adapter are interchangeable. Each segmenter carries a
:class:`CategoryMap` from its own labels (semantic ids, COCO ids ...) to goal channels.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from objnav.sim.categories import CATEGORIES, COCO_IDS, GOAL_CATEGORIES, NUM_GOALS, semantic_to_goal_lut
from objnav.types import Observations


@dataclass(frozen=True)
class CategoryMap:
    """A segmenter's label table: ``lut[label]`` is the goal channel of ``label`` or -1."""

    name: str
    lut: np.ndarray  # (num_labels,) int64
    num_channels: int = NUM_GOALS

    def __post_init__(self) -> None:
        lut = np.asarray(self.lut, dtype=np.int64)
        if lut.ndim != 1 or (lut >= self.num_channels).any() or (lut < -1).any():
            raise ValueError(f"category map '{self.name}': lut must be 1-D with values in -1..{self.num_channels - 1}")
        object.__setattr__(self, "lut", lut)

    @classmethod
    def from_pairs(cls, name: str, pairs: Mapping[int, int], num_channels: int = NUM_GOALS) -> "CategoryMap":
        """Build from {label: goal channel}."""
        lut = np.full(max(pairs, default=-1) + 1, -1, dtype=np.int64)
        for label, channel in pairs.items():
            lut[label] = channel
        return cls(name=name, lut=lut, num_channels=num_channels)

    def channel_of(self, label: int) -> int:
        return int(self.lut[label]) if 0 <= label < len(self.lut) else -1


def semantic_category_map() -> CategoryMap:
    """objnav semantic ids (:data:`CATEGORIES`) -> goal channels: id g + 1 -> channel g."""
    return CategoryMap(name="objnav-semantic", lut=semantic_to_goal_lut())


def coco_category_map() -> CategoryMap:
    """MS-COCO ids as SemExp maps them (chair 56 ... tv 62) -> goal channels."""
    return CategoryMap.from_pairs("coco", {COCO_IDS[name]: g for g, name in enumerate(GOAL_CATEGORIES)})


class Segmenter(ABC):
    """Per-goal-category masks or scores from one observation."""

    category_map: CategoryMap
    # True only for the simulator's own labels: goal denoising tuned for exact masks applies.
    ground_truth: bool = False

    @property
    def num_channels(self) -> int:
        return self.category_map.num_channels

    @abstractmethod
    def predict(self, obs: Observations) -> np.ndarray | torch.Tensor:
        """(C, H, W) bool masks or float scores in [0, 1]; channel c is goal index c."""

    def predict_batch(self, observations: Sequence[Observations]) -> torch.Tensor:
        """(B, C, H, W) for a batch; learned segmenters override this to run one forward pass."""
        return torch.stack([torch.as_tensor(self.predict(o)) for o in observations])


class GroundTruthSegmenter(Segmenter):
    """The oracle: the simulator's semantic image, one boolean channel per goal category."""

    ground_truth = True

    def __init__(self, category_map: CategoryMap | None = None) -> None:
        self.category_map = category_map or semantic_category_map()

    def predict(self, obs: Observations) -> np.ndarray:
        if obs.semantic is None:
            raise ValueError("GroundTruthSegmenter: observation field 'semantic' is None "
                             "(enable the semantic sensor, sim.semantic_sensor)")
        sem = np.asarray(obs.semantic)
        if sem.shape != obs.depth.shape:
            raise ValueError(f"GroundTruthSegmenter: 'semantic' is {sem.shape}, 'depth' is {obs.depth.shape}")
        lut = self.category_map.lut
        if sem.size and int(sem.max()) >= len(lut):
            raise ValueError(f"GroundTruthSegmenter: semantic id {int(sem.max())} is not in the category "
                             f"table '{self.category_map.name}' ({len(lut)} ids; {len(CATEGORIES)} categories known)")
        channel = lut[sem]  # (H, W) goal channel or -1
        return channel[None] == np.arange(self.num_channels)[:, None, None]
