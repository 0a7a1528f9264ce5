"""The category table shared by scenes, sensors, episodes and maps.

Semantic ids are indices into :data:`CATEGORIES`. Id 0 is ``void`` (a ray that hit
nothing). The six ObjectNav goal categories come next, so goal index ``g`` (the
``objectgoal`` observation, Habitat's task category id) is semantic id ``g + 1``. Then
come the structural classes and the distractor categories that add clutter.
"""

from __future__ import annotations

import numpy as np

VOID = "void"
GOAL_CATEGORIES: tuple[str, ...] = ("chair", "couch", "potted plant", "bed", "toilet", "tv")
STRUCTURE_CATEGORIES: tuple[str, ...] = ("wall", "floor", "ceiling", "door frame")
DISTRACTOR_CATEGORIES: tuple[str, ...] = (
    "dining table",
    "sink",
    "refrigerator",
    "cabinet",
    "shelf",
    "desk",
    "bathtub",
    "counter",
    "stove",
    "nightstand",
    "rug",
    # v2 clutter: the small non-goal things real rooms are full of, and goal look-alikes.
    "stool",
    "bench",
    "ottoman",
    "coffee table",
    "lamp",
    "box",
    "books",
    "toy",
    "bin",
    "laundry",
    "bag",
    "appliance",
    "monitor",
    "speaker",
    "picture",
    "mirror",
    "bottle",
    "vase",
    "bowl",
    "laptop",
)
CATEGORIES: tuple[str, ...] = (VOID, *GOAL_CATEGORIES, *STRUCTURE_CATEGORIES, *DISTRACTOR_CATEGORIES)
CATEGORY_ID: dict[str, int] = {name: i for i, name in enumerate(CATEGORIES)}
NUM_GOALS = len(GOAL_CATEGORIES)

# MS-COCO ids of the goal categories as SemExp maps them (for Mask R-CNN adapters).
COCO_IDS: dict[str, int] = {
    "chair": 56,
    "couch": 57,
    "potted plant": 58,
    "bed": 59,
    "toilet": 61,
    "tv": 62,
}


def category_id(name: str) -> int:
    """Semantic id of a category name; a clear error for an unknown one."""
    try:
        return CATEGORY_ID[name]
    except KeyError:
        raise ValueError(
            f"unknown category '{name}' (known: {', '.join(CATEGORIES[1:])})"
        ) from None


def goal_index(name: str) -> int:
    """Index of a goal category in :data:`GOAL_CATEGORIES` (Habitat's task category id)."""
    if name not in GOAL_CATEGORIES:
        raise ValueError(f"'{name}' is not an ObjectNav goal category (goals: {', '.join(GOAL_CATEGORIES)})")
    return GOAL_CATEGORIES.index(name)


def goal_semantic_id(goal: int) -> int:
    """Semantic id of goal index ``goal``."""
    if not 0 <= goal < NUM_GOALS:
        raise ValueError(f"goal index {goal} out of range 0..{NUM_GOALS - 1}")
    return goal + 1


def semantic_to_goal_lut() -> np.ndarray:
    """Lookup table semantic id -> goal index (or -1), for turning semantic images into channels."""
    lut = np.full(len(CATEGORIES), -1, dtype=np.int64)
    for g in range(NUM_GOALS):
        lut[goal_semantic_id(g)] = g
    return lut
