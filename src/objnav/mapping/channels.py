"""Named channels of the semantic map m_t (paper Sec. III-B): K = 2 + C.

========  =====================================================
channel   meaning (1 = yes, 0 = unknown / no)
========  =====================================================
0         OBSTACLE: a point between the obstacle heights fell here
1         EXPLORED: any valid depth point (floor included) fell here
2 + c     category c (goal index c, semantic id c + 1), any height
========  =====================================================
"""

from __future__ import annotations

from objnav.mapping.config import MappingConfig

OBSTACLE = 0
EXPLORED = 1
FIRST_CATEGORY = 2


def num_map_channels(cfg: MappingConfig) -> int:
    """K = 2 + C channels of the global (and local) map."""
    return FIRST_CATEGORY + cfg.num_categories


def category_channel(goal: int, cfg: MappingConfig) -> int:
    """Map channel of goal category index ``goal``."""
    if not 0 <= goal < cfg.num_categories:
        raise ValueError(f"goal index {goal} out of range 0..{cfg.num_categories - 1}")
    return FIRST_CATEGORY + goal
