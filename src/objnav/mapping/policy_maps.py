"""The map tensor every long-term-goal policy sees, built once here (SemExp's layout, extended).

Shape (B, N, L, L), L = ``local_cells`` (240), N = :func:`policy_channels`. "local" channels
are the agent's window of the global map (:meth:`MapState.recenter` places it); "global"
channels are the whole global map max-pooled to L x L (480 -> 240: factor 2).

=================  =============================================================
channel            content
=================  =============================================================
0                  local obstacle
1                  local explored
2                  local current location ((2r+1)^2 square, r = location_radius_cells)
3                  local past locations (visited trajectory)
4                  global obstacle (max-pooled)
5                  global explored (max-pooled)
6                  global current location (square of radius r in pooled cells)
7                  global past locations (max-pooled)
8 .. 8+C-1         local categories; order set by ``goal_channel``:
                   "none": table order (goal index 0 .. C-1);
                   "first": the target's channel at 8, the others after it in table order;
                   "extra": the target's channel at 8, then all C in table order (N = 9 + C)
=================  =============================================================
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

from objnav.mapping.channels import EXPLORED, FIRST_CATEGORY, OBSTACLE
from objnav.mapping.config import GoalChannel, MappingConfig
from objnav.mapping.state import MapState

LOCAL_OBSTACLE, LOCAL_EXPLORED, LOCAL_LOCATION, LOCAL_VISITED = 0, 1, 2, 3
GLOBAL_OBSTACLE, GLOBAL_EXPLORED, GLOBAL_LOCATION, GLOBAL_VISITED = 4, 5, 6, 7
POLICY_FIRST_CATEGORY = 8


def policy_channels(cfg: MappingConfig) -> int:
    """Number of channels N of :func:`policy_input` under ``cfg``."""
    extra = 1 if cfg.goal_channel == GoalChannel.EXTRA else 0
    return POLICY_FIRST_CATEGORY + cfg.num_categories + extra


def _mark_square(plane: torch.Tensor, row: int, col: int, radius: int) -> None:
    """Set a (2r+1)^2 square of ``plane`` (H, W) around (row, col) to 1, clipped at the edges."""
    h, w = plane.shape
    r0, r1 = max(row - radius, 0), min(row + radius + 1, h)
    c0, c1 = max(col - radius, 0), min(col + radius + 1, w)
    if r0 < r1 and c0 < c1:
        plane[r0:r1, c0:c1] = 1.0


def _pool(grid: torch.Tensor, size: int) -> torch.Tensor:
    """Max-pool (B, C, G, G) to (B, C, size, size); a plain 2x2 pool when G = 2 * size."""
    g = grid.shape[-1]
    if g % size == 0:
        k = g // size
        return F.max_pool2d(grid, k) if k > 1 else grid
    return F.adaptive_max_pool2d(grid, size)


def _category_order(goal: torch.Tensor, num_categories: int, mode: GoalChannel) -> torch.Tensor:
    """(B, n) indices into the category channels for each element's target."""
    base = torch.arange(num_categories, device=goal.device)
    if mode == GoalChannel.NONE:
        return base.expand(goal.shape[0], -1)
    if mode == GoalChannel.FIRST:  # stable sort: the target (key 0) first, the rest in table order
        return torch.argsort((base[None] != goal[:, None]).int(), dim=1, stable=True)
    return torch.cat([goal[:, None], base.expand(goal.shape[0], -1)], dim=1)


def policy_input(
    state: MapState, goal: int | Sequence[int] | torch.Tensor, cfg: MappingConfig
) -> torch.Tensor:
    """(B, N, L, L) float32 policy input; see the module docstring for the channel table."""
    b, l = state.batch_size, cfg.local_cells
    if state.local_cells != l or state.global_cells != cfg.global_cells:
        raise ValueError("map state geometry does not match the mapping config")
    goal_t = torch.as_tensor(goal, dtype=torch.long, device=state.device).reshape(-1)
    if goal_t.numel() == 1 and b > 1:
        goal_t = goal_t.expand(b)
    if goal_t.numel() != b:
        raise ValueError(f"{goal_t.numel()} goals for a map batch of {b}")
    if bool(((goal_t < 0) | (goal_t >= cfg.num_categories)).any()):
        raise ValueError(f"goal indices {goal_t.tolist()} out of range 0..{cfg.num_categories - 1}")

    c, radius = cfg.num_categories, cfg.location_radius_cells
    out = torch.zeros(b, policy_channels(cfg), l, l, device=state.device)
    order = _category_order(goal_t, c, cfg.goal_channel).tolist()
    origin = state.local_origin.tolist()
    local_agent = state.agent_local_cells().tolist()
    scale = l / state.global_cells
    global_agent = (state.agent_cells_float() * scale).floor().long().tolist()
    # written straight into the output: one copy per block, no intermediate crops
    for i in range(b):
        r0, c0 = origin[i]
        rows, cols = slice(r0, r0 + l), slice(c0, c0 + l)
        maps = state.maps[i, :, rows, cols]
        out[i, LOCAL_OBSTACLE] = maps[OBSTACLE]
        out[i, LOCAL_EXPLORED] = maps[EXPLORED]
        out[i, LOCAL_VISITED] = state.visited[i, rows, cols]
        if cfg.goal_channel == GoalChannel.NONE:
            out[i, POLICY_FIRST_CATEGORY:] = maps[FIRST_CATEGORY:]
        else:
            index = torch.tensor(order[i], device=state.device) + FIRST_CATEGORY
            out[i, POLICY_FIRST_CATEGORY:] = maps.index_select(0, index)
        _mark_square(out[i, LOCAL_LOCATION], *local_agent[i], radius)
        _mark_square(out[i, GLOBAL_LOCATION], *global_agent[i], radius)
    out[:, GLOBAL_OBSTACLE : GLOBAL_EXPLORED + 1] = _pool(state.maps[:, OBSTACLE : EXPLORED + 1], l)
    out[:, GLOBAL_VISITED] = _pool(state.visited[:, None], l)[:, 0]
    return out
