"""Perception: segmenters that turn observations into per-goal-category channels."""

from objnav.perception.segmenter import (
    CategoryMap,
    GroundTruthSegmenter,
    Segmenter,
    coco_category_map,
    semantic_category_map,
)

__all__ = ["CategoryMap", "GroundTruthSegmenter", "Segmenter", "coco_category_map", "semantic_category_map"]
