"""The explicit map state: global maps, visited cells, poses and the local window.

Map indexing convention (every map in objnav): ``map[row, col]`` with ``col`` growing with
+x and ``row`` growing with +y of the episode-start frame (start = origin, facing +x, y to
the agent's left). Pictures therefore need ``imshow(..., origin="lower")`` to show +y up.
The start pose sits at the centre of the global map, p0 = (M/2, M/2, 0) in cells (paper
Sec. III-B): a start-frame point (x, y) metres has continuous cell coordinates
``col = x / cell_m + M/2``, ``row = y / cell_m + M/2`` and lies in cell
``(floor(row), floor(col))``; cell (r, c) covers x in [(c - M/2) cell_m, (c + 1 - M/2) cell_m).
Points outside the global map are dropped; the agent's own cell is clamped to the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from objnav.mapping.channels import num_map_channels
from objnav.mapping.config import MappingConfig


def metres_to_cells(xy: np.ndarray | torch.Tensor, cell_m: float, global_cells: int) -> np.ndarray | torch.Tensor:
    """Start-frame (..., 2) metres (x, y) -> continuous (..., 2) cells (row, col)."""
    half = global_cells / 2.0
    x, y = xy[..., 0], xy[..., 1]
    rc = (y / cell_m + half, x / cell_m + half)
    if isinstance(xy, torch.Tensor):
        return torch.stack(rc, dim=-1)
    return np.stack(rc, axis=-1)


def metres_to_cell_index(x: float, y: float, cell_m: float, global_cells: int) -> tuple[int, int]:
    """The (row, col) cell holding start-frame point (x, y); may lie outside the map."""
    half = global_cells / 2.0
    return int(np.floor(y / cell_m + half)), int(np.floor(x / cell_m + half))


def cells_to_metres(rc: np.ndarray | torch.Tensor, cell_m: float, global_cells: int) -> np.ndarray | torch.Tensor:
    """(..., 2) cell indices (row, col) -> (..., 2) start-frame metres (x, y) of the cell centres."""
    half = global_cells / 2.0
    row, col = rc[..., 0], rc[..., 1]
    xy = ((col + 0.5 - half) * cell_m, (row + 0.5 - half) * cell_m)
    if isinstance(rc, torch.Tensor):
        return torch.stack(xy, dim=-1)
    return np.stack(xy, axis=-1)


@dataclass
class MapState:
    """Everything the mapper remembers about B episodes; the mapper itself is stateless.

    ``maps`` (B, K, G, G) float32 in [0, 1] (channels in :mod:`objnav.mapping.channels`);
    ``visited`` (B, G, G) past locations (the trajectory, 1 on every cell passed);
    ``pose`` (B, 3) the last integrated start-frame pose (x m, y m, theta rad);
    ``local_origin`` (B, 2) int64 (row, col) of the local window's first cell in the global map.
    """

    maps: torch.Tensor
    visited: torch.Tensor
    pose: torch.Tensor
    local_origin: torch.Tensor
    cell_m: float
    local_cells: int

    @classmethod
    def empty(cls, batch_size: int, cfg: MappingConfig, device: torch.device | str = "cpu") -> "MapState":
        """Blank maps with every agent at the start pose and the window centred on it."""
        g = cfg.global_cells
        state = cls(
            maps=torch.zeros(batch_size, num_map_channels(cfg), g, g, device=device),
            visited=torch.zeros(batch_size, g, g, device=device),
            pose=torch.zeros(batch_size, 3, device=device),
            local_origin=torch.zeros(batch_size, 2, dtype=torch.long, device=device),
            cell_m=cfg.cell_m,
            local_cells=cfg.local_cells,
        )
        state.recenter()
        return state

    @property
    def batch_size(self) -> int:
        return self.maps.shape[0]

    @property
    def num_channels(self) -> int:
        return self.maps.shape[1]

    @property
    def global_cells(self) -> int:
        return self.maps.shape[-1]

    @property
    def device(self) -> torch.device:
        return self.maps.device

    def batch_mask(self, mask: torch.Tensor | np.ndarray | None) -> torch.Tensor:
        """(B,) bool from a mask (None = all elements), checked against the batch size."""
        if mask is None:
            return torch.ones(self.batch_size, dtype=torch.bool, device=self.device)
        m = torch.as_tensor(mask, device=self.device).reshape(-1).bool()
        if m.numel() != self.batch_size:
            raise ValueError(f"mask has {m.numel()} entries, the map batch has {self.batch_size}")
        return m

    def agent_cells_float(self) -> torch.Tensor:
        """(B, 2) continuous (row, col) of the agents (the paper's pose in cells, swapped)."""
        return metres_to_cells(self.pose[:, :2], self.cell_m, self.global_cells)

    def agent_cells(self) -> torch.Tensor:
        """(B, 2) int64 (row, col) cell of each agent, clamped to the global map."""
        return self.agent_cells_float().floor().long().clamp(0, self.global_cells - 1)

    def agent_local_cells(self) -> torch.Tensor:
        """(B, 2) int64 (row, col) of each agent inside its local window (may lie outside it)."""
        return self.agent_cells() - self.local_origin

    def reset(self, mask: torch.Tensor | np.ndarray | None = None) -> None:
        """Start new episodes for the masked elements: blank maps, start pose, centred window."""
        m = self.batch_mask(mask)
        if not bool(m.any()):
            return
        self.maps[m] = 0.0
        self.visited[m] = 0.0
        self.pose[m] = 0.0
        self.recenter(m)

    def recenter(self, mask: torch.Tensor | np.ndarray | None = None) -> None:
        """Move the masked local windows so their agents sit at the window centre (L // 2).

        Near the global map's border the window is clamped inside the map (as SemExp does),
        so the agent is then off-centre. The agent calls this when it picks a new long-term
        goal or when :meth:`near_window_edge` says so.
        """
        m = self.batch_mask(mask)
        half = self.local_cells // 2
        origin = (self.agent_cells() - half).clamp(0, self.global_cells - self.local_cells)
        self.local_origin = torch.where(m[:, None], origin, self.local_origin)

    def near_window_edge(self, margin_cells: int) -> torch.Tensor:
        """(B,) bool: the agent is within ``margin_cells`` of its window's edge (or outside it)."""
        local = self.agent_local_cells()
        lo, hi = margin_cells, self.local_cells - 1 - margin_cells
        return ((local < lo) | (local > hi)).any(dim=1)

    def window_indices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L) row and column indices of each local window in the global map."""
        steps = torch.arange(self.local_cells, device=self.device)
        return self.local_origin[:, 0:1] + steps, self.local_origin[:, 1:2] + steps

    def crop_local(self, grid: torch.Tensor) -> torch.Tensor:
        """Cut each element's local window out of a (B, ..., G, G) global tensor -> (B, ..., L, L)."""
        if grid.shape[0] != self.batch_size or grid.shape[-2:] != self.maps.shape[-2:]:
            raise ValueError(f"grid of shape {tuple(grid.shape)} does not match the maps {tuple(self.maps.shape)}")
        rows, cols = self.window_indices()
        out = [grid[b, ..., rows[b, 0] : rows[b, -1] + 1, cols[b, 0] : cols[b, -1] + 1] for b in range(self.batch_size)]
        return torch.stack(out)

    def local_maps(self) -> torch.Tensor:
        """(B, K, L, L) local windows of the maps."""
        return self.crop_local(self.maps)

    def local_visited(self) -> torch.Tensor:
        """(B, L, L) local windows of the visited map."""
        return self.crop_local(self.visited)
