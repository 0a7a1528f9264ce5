"""DrQ's action <-> local-map cell mapping: a long-term goal in [-1, 1]^2 is a cell of the
size x size local map (:mod:`objnav.agents.drq` re-exports both functions)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor


def action_to_cell(action: Tensor | np.ndarray, size: int) -> tuple[Tensor | np.ndarray, Tensor | np.ndarray]:
    """Map actions (..., 2) in [-1, 1] to (row, col) cells of a size x size local map.

    ``action[..., 0]`` is the row (-1 = top, row 0), ``action[..., 1]`` the column (-1 =
    left). [-1, 1] is cut into ``size`` equal bins; +1 falls into the last cell.
    """
    if isinstance(action, Tensor):
        cells = ((action + 1.0) * 0.5 * size).floor().long().clamp(0, size - 1)
    else:
        cells = np.clip(np.floor((np.asarray(action) + 1.0) * 0.5 * size), 0, size - 1).astype(np.int64)
    return cells[..., 0], cells[..., 1]


def cell_to_action(row: Any, col: Any, size: int) -> Tensor | np.ndarray:
    """Inverse of :func:`action_to_cell`: the action at the centre of cell (row, col)."""
    if isinstance(row, Tensor):
        return torch.stack([row, col], -1).float().add(0.5).mul(2.0 / size).sub(1.0)
    return (np.stack([np.asarray(row), np.asarray(col)], -1) + 0.5) * (2.0 / size) - 1.0
