"""Perception: segmenters that turn observations into per-goal-category channels.

Names are imported lazily so that ``objnav.config`` (which needs only
:class:`PerceptionConfig`) does not pull in torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CategoryMap": "segmenter",
    "GroundTruthSegmenter": "segmenter",
    "Segmenter": "segmenter",
    "coco_category_map": "segmenter",
    "semantic_category_map": "segmenter",
    "PerceptionConfig": "config",
    "SegmenterTrainConfig": "config",
    "LearnedSegmenter": "learned",
    "WeightsError": "learned",
    "MaskRCNNSegmenter": "maskrcnn",
    "detections_to_channels": "maskrcnn",
    "torchvision_category_map": "maskrcnn",
    "make_segmenter": "factory",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'objnav.perception' has no attribute '{name}'")
    return getattr(importlib.import_module(f"objnav.perception.{_EXPORTS[name]}"), name)
