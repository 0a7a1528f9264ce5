"""Settings of the semantic mapper and of the policy input built from its maps."""

from __future__ import annotations

from dataclasses import dataclass

MAP_CELL_M = 0.05
GLOBAL_MAP_CELLS = 480  # 24 m at 5 cm (SemExp)
LOCAL_MAP_CELLS = 240  # 12 m window re-centred on the agent


@dataclass
class MappingConfig:
    """Semantic map geometry (SPEC section 3). K = 2 + num_categories channels."""

    cell_m: float = MAP_CELL_M
    global_cells: int = GLOBAL_MAP_CELLS
    local_cells: int = LOCAL_MAP_CELLS
    num_categories: int = 6

    def validate(self) -> None:
        if self.local_cells > self.global_cells:
            raise ValueError("mapping.local_cells must not exceed mapping.global_cells")
        if self.cell_m <= 0:
            raise ValueError("mapping.cell_m must be positive")
