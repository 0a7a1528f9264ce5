"""Depth pixels -> 3-D points in the episode-start frame, and the gap filler.

Frames: camera (x right, y down, z forward, as :meth:`CameraIntrinsics.pixel_rays`);
agent/base (x forward, y left, z up, origin on the floor under the camera); start frame
(the agent frame at the episode start). The camera sits ``height_m`` above the floor,
pitched down by ``tilt_deg``; its right, down and forward axes in the agent frame are
``(0, -1, 0)``, ``(-sin t, 0, -cos t)`` and ``(cos t, 0, -sin t)``. So a pixel of z-depth d
with ray r = (rx, ry, 1) is at ``d * D + (0, 0, h)`` in the agent frame, with the per-pixel
direction ``D = (cos t - ry sin t, -rx, -sin t - ry cos t)``, computed once per camera.
The floor is z = 0 (camera height below the camera).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from objnav.types import CameraIntrinsics, CameraPose


def agent_frame_directions(intrinsics: CameraIntrinsics, camera: CameraPose) -> torch.Tensor:
    """(H, W, 3) agent-frame displacement per metre of z-depth for every pixel."""
    rays = torch.from_numpy(intrinsics.pixel_rays()).double()
    t = math.radians(camera.tilt_deg)
    rx, ry = rays[..., 0], rays[..., 1]
    fwd = math.cos(t) - ry * math.sin(t)
    left = -rx
    up = -math.sin(t) - ry * math.cos(t)
    return torch.stack([fwd, left, up], dim=-1).float()


class DirectionCache:
    """Agent-frame pixel directions per (intrinsics, camera poses, device), built once."""

    def __init__(self) -> None:
        self._cache: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}

    def get(
        self, intrinsics: CameraIntrinsics, cameras: Sequence[CameraPose], device: torch.device
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(B or 1, H, W, 3) directions and (B or 1, 1, 1) camera heights."""
        key = (intrinsics, tuple(cameras), str(device))
        hit = self._cache.get(key)
        if hit is None:
            unique = {c: agent_frame_directions(intrinsics, c) for c in set(cameras)}
            dirs = torch.stack([unique[c] for c in cameras]).to(device)
            heights = torch.tensor([c.height_m for c in cameras], dtype=torch.float32, device=device)
            hit = (dirs, heights[:, None, None])
            self._cache[key] = hit
        return hit


def points_in_start_frame(
    depth: torch.Tensor, dirs: torch.Tensor, heights: torch.Tensor, poses: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """X, Y, Z (each B, H, W) start-frame coordinates of every pixel of ``depth`` (B, H, W)."""
    fwd = depth * dirs[..., 0]
    left = depth * dirs[..., 1]
    z = depth * dirs[..., 2] + heights
    c = torch.cos(poses[:, 2])[:, None, None]
    s = torch.sin(poses[:, 2])[:, None, None]
    x = poses[:, 0, None, None] + c * fwd - s * left
    y = poses[:, 1, None, None] + s * fwd + c * left
    return x, y, z


@dataclass
class FillPoints:
    """Points interpolated between neighbouring pixels that see one surface.

    ``xyz`` (N, 3) start frame, ``batch`` (N,) int64, ``band`` (N,) height band shared by
    both end points, ``scores`` (N, C) the smaller of the two end points' scores (or None).
    """

    xyz: torch.Tensor
    batch: torch.Tensor
    band: torch.Tensor
    scores: torch.Tensor | None


def _pairs(valid: torch.Tensor, band: torch.Tensor, xyz: torch.Tensor, dim: int, max_gap_sq: float,
           spacing_sq: float) -> torch.Tensor:
    """Flat pixel indices i whose next pixel along ``dim`` (1 rows, 2 columns) is a like neighbour."""
    n = valid.shape[dim]
    full = torch.zeros_like(valid)
    if n < 2:
        return full.view(-1).nonzero().squeeze(1)
    a = [slice(None)] * 3
    b = [slice(None)] * 3
    a[dim], b[dim] = slice(0, n - 1), slice(1, n)
    a_, b_ = tuple(a), tuple(b)
    dx = xyz[0][b_] - xyz[0][a_]
    dy = xyz[1][b_] - xyz[1][a_]
    dz = xyz[2][b_] - xyz[2][a_]
    d2 = dx * dx + dy * dy
    full[a_] = valid[a_] & valid[b_] & (band[a_] == band[b_]) & (d2 + dz * dz <= max_gap_sq) & (d2 > spacing_sq)
    return full.view(-1).nonzero().squeeze(1)


def fill_gaps(
    x: torch.Tensor,
    y: torch.Tensor,
    z: torch.Tensor,
    valid: torch.Tensor,
    band: torch.Tensor,
    scores: torch.Tensor | None,
    max_gap_m: float,
    spacing_m: float,
) -> FillPoints | None:
    """Points every ``spacing_m`` (floor-plane distance) between like neighbouring pixels.

    A pixel is paired with its right and its lower neighbour when both are valid, in the
    same height band and at most ``max_gap_m`` apart in 3-D; farther apart is a depth
    discontinuity, and nothing is known between the two. ``x``, ``y``, ``z``, ``valid``,
    ``band`` are (B, H, W); ``scores`` (B, C, H, W) or None.
    """
    bsz, h, w = x.shape
    batch = torch.arange(bsz, device=x.device, dtype=x.dtype)[:, None, None].expand(bsz, h, w)
    packed = torch.stack([x, y, z, band.to(x.dtype), batch], dim=-1).view(-1, 5)
    if scores is not None:
        packed = torch.cat([packed, scores.permute(0, 2, 3, 1).reshape(-1, scores.shape[1])], dim=1)
    starts, ends = [], []
    for dim, step in ((1, w), (2, 1)):
        idx = _pairs(valid, band, (x, y, z), dim, max_gap_m**2, spacing_m**2)
        starts.append(idx)
        ends.append(idx + step)
    start = torch.cat(starts)
    if start.numel() == 0:
        return None
    a = packed.index_select(0, start)
    b = packed.index_select(0, torch.cat(ends))
    delta = b[:, :3] - a[:, :3]
    counts = torch.floor(torch.hypot(delta[:, 0], delta[:, 1]) / spacing_m).clamp_min(1)
    first = torch.cumsum(counts, 0) - counts
    # one row per pair: start point, delta, first output row, count, smaller scores
    rows = [a[:, :5], delta, first[:, None], counts[:, None]]
    if scores is not None:
        rows.append(torch.minimum(a[:, 5:], b[:, 5:]))
    table = torch.cat(rows, dim=1)
    pair_of = torch.repeat_interleave(counts.long())
    rep = table.index_select(0, pair_of)
    k = torch.arange(len(pair_of), device=x.device, dtype=x.dtype) - rep[:, 8] + 1.0
    t = (k / (rep[:, 9] + 1.0))[:, None]
    xyz = rep[:, :3] + t * rep[:, 5:8]
    sc = rep[:, 10:] if scores is not None else None
    return FillPoints(xyz=xyz, batch=rep[:, 4].long(), band=rep[:, 3].to(band.dtype), scores=sc)
