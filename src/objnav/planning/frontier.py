"""Frontier cells: where the explored, free map meets the unexplored part."""

from __future__ import annotations

import numpy as np


def frontier_mask(explored: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """(H, W) bool: explored, obstacle-free cells with an unexplored 4-neighbour.

    Outside the map counts as explored (nothing can be seen there), so the map's border is
    no frontier. Used by the planner's last fallback and by the nearest-frontier baseline.
    """
    explored = np.asarray(explored, dtype=bool)
    obstacle = np.asarray(obstacle, dtype=bool)
    if explored.shape != obstacle.shape:
        raise ValueError(f"frontier_mask: explored {explored.shape} and obstacle {obstacle.shape} differ")
    padded = np.pad(explored, 1, mode="constant", constant_values=True)
    unexplored_neighbour = (
        ~padded[:-2, 1:-1] | ~padded[2:, 1:-1] | ~padded[1:-1, :-2] | ~padded[1:-1, 2:]
    )
    return explored & ~obstacle & unexplored_neighbour
