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
from objnav.mapping.config import MappingConfig
from objnav.mapping.state import MapState

LOCAL_OBSTACLE, LOCAL_EXPLORED, LOCAL_LOCATION, LOCAL_VISITED = 0, 1, 2, 3
GLOBAL_OBSTACLE, GLOBAL_EXPLORED, GLOBAL_LOCATION, GLOBAL_VISITED = 4, 5, 6, 7
POLICY_FIRST_CATEGORY = 8


def policy_channels(cfg: MappingConfig) -> int:
    """Number of channels N of :func:`policy_input` under ``cfg``."""
    extra = 1 if cfg.goal_channel == "extra" else 0
    return POLICY_FIRST_CATEGORY + cfg.num_categories + extra


def _square(size: int, centres: torch.Tensor, radius: int) -> torch.Tensor:
    """(B, size, size) with a (2r+1)^2 square of ones at each (row, col) centre, clipped."""
    b = centres.shape[0]
    steps = torch.arange(size, device=centres.device)
    rows = (steps[None] - centres[:, 0:1]).abs() <= radius  # (B, size)
    cols = (steps[None] - centres[:, 1:2]).abs() <= radius
    return (rows[:, :, None] & cols[:, None, :]).float().reshape(b, size, size)


def _category_order(goal: torch.Tensor, num_categories: int, mode: str) -> torch.Tensor:
    """(B, n) indices into the category channels for each element's target."""
    base = torch.arange(num_categories, device=goal.device)
    if mode == "none":
        return base.expand(goal.shape[0], -1)
    if mode == "first":  # stable sort: the target (key 0) first, the rest in table order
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

    local = state.local_maps()
    radius = cfg.location_radius_cells
    local_loc = _square(l, state.agent_local_cells(), radius)
    whole = torch.stack([state.maps[:, OBSTACLE], state.maps[:, EXPLORED], state.visited], dim=1)
    pooled = F.adaptive_max_pool2d(whole, l)  # (B, 3, L, L): obstacle, explored, visited
    scale = torch.tensor([l / state.global_cells] * 2, device=state.device)
    global_loc = _square(l, (state.agent_cells_float() * scale).floor().long(), radius)
    cats = local[:, FIRST_CATEGORY:]
    order = _category_order(goal_t, cfg.num_categories, cfg.goal_channel)
    cats = torch.gather(cats, 1, order[:, :, None, None].expand(-1, -1, l, l))
    out = torch.cat(
        [
            local[:, OBSTACLE : OBSTACLE + 1],
            local[:, EXPLORED : EXPLORED + 1],
            local_loc[:, None],
            state.local_visited()[:, None],
            pooled[:, 0:2],
            global_loc[:, None],
            pooled[:, 2:3],
            cats,
        ],
        dim=1,
    )
    return out
