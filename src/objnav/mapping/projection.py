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
from collections import OrderedDict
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


DIRECTION_CACHE_SIZE = 8  # camera set-ups kept (a robot whose tilt changes would grow it)


class DirectionCache:
    """Agent-frame pixel directions per (intrinsics, camera poses, device), built once."""

    def __init__(self, size: int = DIRECTION_CACHE_SIZE) -> None:
        self._cache: OrderedDict[tuple, tuple[torch.Tensor, torch.Tensor]] = OrderedDict()
        self._size = size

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
            if len(self._cache) > self._size:
                self._cache.popitem(last=False)
        self._cache.move_to_end(key)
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

    ``x``, ``y`` (N,) start frame, ``batch`` (N,) int64, ``band`` (N,) height band shared by
    both end points, ``scores`` one (N,) tensor per category channel: the smaller of the two
    end points' scores.
    """

    x: torch.Tensor
    y: torch.Tensor
    batch: torch.Tensor
    band: torch.Tensor
    scores: list[torch.Tensor]


def _pairs(valid: torch.Tensor, band: torch.Tensor, xyz: tuple[torch.Tensor, ...], dim: int, max_gap_sq: float,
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


def _segment_ids(first: torch.Tensor, total: int) -> torch.Tensor:
    """(total,) index of the segment each position falls in, segments starting at ``first``.

    The same as ``repeat_interleave(counts)`` for positive counts, but that kernel always
    goes parallel (grain 1), which wakes an OpenMP worker every frame.
    """
    marks = torch.zeros(total, dtype=torch.long, device=first.device)
    marks.index_add_(0, first[1:], torch.ones_like(first[1:]))
    return torch.cumsum(marks, 0)


def fill_gaps(
    x: torch.Tensor,
    y: torch.Tensor,
    z: torch.Tensor,
    valid: torch.Tensor,
    band: torch.Tensor,
    scores: list[torch.Tensor],
    max_gap_m: float,
    spacing_m: float,
) -> FillPoints | None:
    """Points every ``spacing_m`` (floor-plane distance) between like neighbouring pixels.

    A pixel is paired with its right and its lower neighbour when both are valid, in the
    same height band and at most ``max_gap_m`` apart in 3-D; farther apart is a depth
    discontinuity, and nothing is known between the two. ``x``, ``y``, ``z``, ``valid``,
    ``band`` and each of ``scores`` are (B, H, W). Works on 1-D gathers of the pairs only:
    at batch 1 no tensor reaches torch's parallel grain size, so no OpenMP worker wakes
    (and spins) for a frame.
    """
    h, w = x.shape[1:]
    starts, ends = [], []
    for dim, step in ((1, w), (2, 1)):
        idx = _pairs(valid, band, (x, y, z), dim, max_gap_m**2, spacing_m**2)
        starts.append(idx)
        ends.append(idx + step)
    start, end = torch.cat(starts), torch.cat(ends)
    if start.numel() == 0:
        return None
    fx, fy = x.reshape(-1), y.reshape(-1)
    ax, ay = fx.index_select(0, start), fy.index_select(0, start)
    dx, dy = fx.index_select(0, end) - ax, fy.index_select(0, end) - ay
    counts = (torch.hypot(dx, dy) / spacing_m).long().clamp_min(1).to(x.dtype)  # floor of a positive
    first = torch.cumsum(counts, 0) - counts
    pair_of = _segment_ids(first.long(), int(first[-1] + counts[-1]))  # output point -> its pair
    k = torch.arange(len(pair_of), device=x.device, dtype=x.dtype) - first.index_select(0, pair_of) + 1.0
    t = k / (counts.index_select(0, pair_of) + 1.0)
    out_x = ax.index_select(0, pair_of) + t * dx.index_select(0, pair_of)
    out_y = ay.index_select(0, pair_of) + t * dy.index_select(0, pair_of)
    start_of = start.index_select(0, pair_of)
    sc = []
    for s in scores:
        flat = s.reshape(-1)
        pair_min = torch.minimum(flat.index_select(0, start), flat.index_select(0, end))
        sc.append(pair_min.index_select(0, pair_of))
    return FillPoints(
        x=out_x,
        y=out_y,
        batch=torch.div(start_of, h * w, rounding_mode="floor"),
        band=band.reshape(-1).index_select(0, start_of),
        scores=sc,
    )
