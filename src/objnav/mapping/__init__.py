"""Semantic mapping (paper Sec. III-B): a stateless batched mapper beside an explicit MapState.

Names are imported lazily so that the run config (:mod:`objnav.train.config`, which needs
only :class:`MappingConfig`) does not pull in torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "EXPLORED": "channels",
    "FIRST_CATEGORY": "channels",
    "OBSTACLE": "channels",
    "category_channel": "channels",
    "num_map_channels": "channels",
    "MappingConfig": "config",
    "SemanticMapper": "mapper",
    "policy_channels": "policy_maps",
    "policy_input": "policy_maps",
    "MapState": "state",
    "cells_to_metres": "state",
    "metres_to_cell_index": "state",
    "metres_to_cells": "state",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'objnav.mapping' has no attribute '{name}'")
    return getattr(importlib.import_module(f"objnav.mapping.{_EXPORTS[name]}"), name)
