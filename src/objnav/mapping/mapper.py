"""The semantic mapper: a stateless, batched operator that folds frames into a MapState.

Per frame: depth -> camera-frame points (``pixel_rays * depth``) -> agent frame (camera
height and tilt) -> start frame (pose) -> global cells, splatted straight into the global
map with one vectorised ``scatter_reduce_(amax)`` per channel over all pixels (a pixel that
must mark nothing scatters a 0, so no boolean indexing is needed). There is no egocentric
map and no ``grid_sample`` rotation, so nothing is resampled twice, and no voxel grid is
built or rounded: points are enough, since neighbouring pixels are joined where they see
one surface. Height bands (floor z = 0):

* obstacle: points in the body's obstacle band (``Embodiment.obstacle_band_m``: floor
  clearance <= z <= agent height), the band the simulator's navigable grid uses too;
* explored: every valid point (floor included);
* category c: points whose score for c is at least ``category_min_score``, at any height
  (a tv on a wall is mapped; SemExp kept only 25-85 cm).

Depth is metric z-depth already (no denormalisation). Invalid pixels: depth <= 0, at or
beyond the far limit (no return), +-inf, NaN (a ValueError naming the batch element unless
``drop_nan_depth``), beyond ``map_range_m``. Where neighbouring pixels see one surface their
points are joined by interpolated points (:func:`~objnav.mapping.projection.fill_gaps`), so
far floor and grazing walls leave no holes (at 160x120 the floor 5 m ahead is sampled every
~25 cm). Maps only ever grow within an episode; the visited channel of the state gets the
segment between the previous and the new pose of each agent.

Speed: at batch 1 every tensor of an update stays below torch's parallel grain size (and
``torch.floor``, whose kernel goes parallel from 2048 elements, is not used), so with 2
torch threads no OpenMP worker is woken: a woken one spins after each parallel region,
which on a loaded 2-core machine made an update 5-15x slower.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from objnav.embodiment import Embodiment
from objnav.mapping.channels import EXPLORED, FIRST_CATEGORY, OBSTACLE, num_map_channels
from objnav.mapping.config import MappingConfig
from objnav.mapping.projection import DirectionCache, fill_gaps, points_in_start_frame
from objnav.mapping.state import MapState
from objnav.perception.segmenter import Segmenter
from objnav.types import FAR_TOLERANCE_M, CameraIntrinsics, CameraPose, Observations

FILL_SPACING_CELLS = 1.0  # interpolated points one cell apart: at most a corner is skipped
PATH_SPACING_CELLS = 0.5  # trajectory samples per cell moved
BAND_FLOOR, BAND_OBSTACLE, BAND_ABOVE = 0, 1, 2

Array = np.ndarray | torch.Tensor


def _as_batch(value: Array, name: str, ndim: int, device: torch.device, dtype: torch.dtype | None) -> torch.Tensor:
    t = torch.as_tensor(value, device=device)
    if dtype is not None:
        t = t.to(dtype)
    if t.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {tuple(t.shape)}")
    return t


class SemanticMapper:
    """Folds batches of depth + category scores + poses into a :class:`MapState`.

    The mapper holds only settings and a cache of per-camera pixel directions; all map
    contents live in the state, so one mapper serves any number of states and devices.
    """

    def __init__(self, cfg: MappingConfig | None = None, body: Embodiment | None = None) -> None:
        self.cfg = cfg or MappingConfig()
        self.cfg.validate()
        self.body = body or Embodiment()
        self.body.validate()
        self.band_m = self.body.obstacle_band_m
        self._dirs = DirectionCache()

    def new_state(self, batch_size: int, device: torch.device | str = "cpu") -> MapState:
        return MapState.empty(batch_size, self.cfg, device)

    def update(
        self,
        state: MapState,
        depth: Array,
        masks: Array | None,
        poses: Array,
        intrinsics: CameraIntrinsics,
        camera: CameraPose | Sequence[CameraPose],
        depth_range: tuple[float, float],
        reset: Array | None = None,
        active: Array | None = None,
    ) -> MapState:
        """Integrate one frame per batch element into ``state`` (in place; returned for chaining).

        ``depth`` (B, H, W) metres; ``masks`` (B, C, H, W) per-goal-category masks (bool or
        integer: binary) or scores in [0, 1] (float), or None; ``poses`` (B, 3) start-frame
        (x, y, theta); ``camera`` one pose for all or one per element; ``reset`` (B,) bool
        clears those elements before this frame (first frame of a new episode);
        ``active`` (B,) bool integrates only those elements (others stay untouched).
        """
        cfg, dev = self.cfg, state.device
        b, k, g = state.batch_size, state.num_channels, state.global_cells
        if k != num_map_channels(cfg) or g != cfg.global_cells:
            raise ValueError(f"map state has {k} channels of {g} cells, the config wants "
                             f"{num_map_channels(cfg)} of {cfg.global_cells}")
        depth_t = _as_batch(depth, "depth", 3, dev, torch.float32)
        poses_t = _as_batch(poses, "poses", 2, dev, torch.float32)
        h, w = depth_t.shape[1:]
        if depth_t.shape[0] != b or poses_t.shape != (b, 3):
            raise ValueError(f"depth {tuple(depth_t.shape)} and poses {tuple(poses_t.shape)} "
                             f"must have batch {b} (poses (B, 3))")
        if (h, w) != (intrinsics.height, intrinsics.width):
            raise ValueError(f"depth is {h}x{w} (HxW) but the intrinsics are {intrinsics.height}x{intrinsics.width}")
        cats, scores = self._scores(masks, b, h, w, dev)
        cameras = [camera] * b if isinstance(camera, CameraPose) else list(camera)
        if len(cameras) != b:
            raise ValueError(f"{len(cameras)} camera poses for a batch of {b}")

        if reset is not None:
            state.reset(reset)
        act = state.batch_mask(active)
        valid = self._valid_pixels(depth_t, depth_range) & act[:, None, None]
        depth_t = torch.where(valid, depth_t, torch.zeros((), device=dev))
        dirs, heights = self._dirs.get(intrinsics, cameras, dev)
        x, y, z = points_in_start_frame(depth_t, dirs, heights, poses_t)
        band = self._band(z)
        batch = torch.arange(b, device=dev)[:, None, None].expand(b, h, w)
        self._splat(state, batch, x, y, band, valid, list(zip(cats, scores)))
        if cfg.fill_max_gap_m > 0:
            fill = fill_gaps(x, y, z, valid, band, scores, cfg.fill_max_gap_m, FILL_SPACING_CELLS * cfg.cell_m)
            if fill is not None:
                ones = torch.ones(fill.batch.shape, dtype=torch.bool, device=dev)
                self._splat(state, fill.batch, fill.x, fill.y, fill.band, ones, list(zip(cats, fill.scores)),
                            count_points=False)
        self._move_agents(state, poses_t, act, reset)
        return state

    def update_from_observations(
        self,
        state: MapState,
        observations: Sequence[Observations],
        segmenter: Segmenter | None = None,
        reset: Array | None = None,
        active: Array | None = None,
    ) -> MapState:
        """Batch B :class:`Observations` (one sensor) and call :meth:`update`.

        ``segmenter`` gives the category channels (None maps no categories).
        """
        if len(observations) != state.batch_size:
            raise ValueError(f"{len(observations)} observations for a map batch of {state.batch_size}")
        first = observations[0]
        for i, obs in enumerate(observations):
            if obs.intrinsics != first.intrinsics or tuple(obs.depth_range) != tuple(first.depth_range):
                raise ValueError(f"observation {i}: intrinsics / depth_range differ from observation 0")
        depth = np.stack([np.asarray(o.depth, dtype=np.float32) for o in observations])
        poses = np.stack([np.asarray(o.pose, dtype=np.float32) for o in observations])
        masks = None
        if segmenter is not None:
            masks = segmenter.predict_batch(observations)
        return self.update(state, depth, masks, poses, first.intrinsics, [o.camera for o in observations],
                           tuple(first.depth_range), reset=reset, active=active)

    # -- pieces ---------------------------------------------------------------------------

    def _scores(
        self, masks: Array | None, b: int, h: int, w: int, dev: torch.device
    ) -> tuple[list[int], list[torch.Tensor]]:
        """The goal categories present in this batch and their float scores, (B, H, W) each.

        Most frames show none or one or two goal categories, so only those channels are
        converted and splatted, one at a time (at batch 1 each tensor stays under torch's
        parallel grain size). Boolean masks are read as uint8: torch's boolean kernels are
        several times slower on CPU.
        """
        if masks is None:
            return [], []
        m = _as_batch(masks, "masks", 4, dev, None)
        if tuple(m.shape) != (b, self.cfg.num_categories, h, w):
            raise ValueError(f"masks must be (B, C, H, W) = {(b, self.cfg.num_categories, h, w)}, got {tuple(m.shape)}")
        if m.dtype == torch.bool:
            m = m.view(torch.uint8)
        elif not torch.is_floating_point(m):
            m = (m != 0).to(torch.uint8)
        floating = torch.is_floating_point(m)
        cats, out = [], []
        for c in range(m.shape[1]):
            channel = m[:, c]
            peak = float(channel.amax())
            if (peak < self.cfg.category_min_score) if floating else (peak <= 0):
                continue
            values = channel.float()
            if floating:
                values = values * (values >= self.cfg.category_min_score)
            cats.append(c)
            out.append(values)
        return cats, out

    def _valid_pixels(self, depth: torch.Tensor, depth_range: tuple[float, float]) -> torch.Tensor:
        nan = torch.isnan(depth)
        if not self.cfg.drop_nan_depth and bool(nan.any()):
            per_item = nan.flatten(1).sum(1)
            first = int(torch.nonzero(per_item)[0, 0])
            raise ValueError(f"depth of batch element {first} has {int(per_item[first])} NaN pixels "
                             "(set mapping.drop_nan_depth to drop them)")
        far = float(depth_range[1])
        valid = (depth > 0) & (depth < far - FAR_TOLERANCE_M)  # false for NaN and +-inf too
        if self.cfg.map_range_m is not None:
            valid &= depth <= self.cfg.map_range_m
        return valid

    def _band(self, z: torch.Tensor) -> torch.Tensor:
        above_min = (z >= self.band_m[0]).to(torch.int8)
        above_max = (z > self.band_m[1]).to(torch.int8)
        return above_min + above_max

    def _splat(
        self,
        state: MapState,
        batch: torch.Tensor,
        x: torch.Tensor,
        y: torch.Tensor,
        band: torch.Tensor,
        valid: torch.Tensor,
        per_category: list[tuple[int, torch.Tensor]],
        count_points: bool = True,
    ) -> None:
        """Write points (tensors of one shape) into the maps by amax scatter.

        ``per_category`` pairs a category index with the points' scores for it. Every point
        is scattered, with value 0 where it must mark nothing, so no boolean indexing (slow
        on CPU) is needed: a zero never lowers a cell.
        """
        g = state.global_cells
        gg = g * g
        half = g / 2.0
        col_f = x / self.cfg.cell_m + half
        row_f = y / self.cfg.cell_m + half
        ok = (valid & (col_f >= 0) & (col_f < g) & (row_f >= 0) & (row_f < g)).reshape(-1)
        # truncation is floor for the non-negative coordinates kept; torch.floor runs
        # through a vectorised-math kernel that goes parallel from 2048 elements (slow, see
        # the module docstring)
        cell = (batch * gg + row_f.long() * g + col_f.long()).reshape(-1)  # b * G^2 + row * G + col
        cell = torch.where(ok, cell, torch.zeros((), dtype=torch.long, device=x.device))
        ok_f = ok.float()
        obstacle = ok_f * (band.reshape(-1) == BAND_OBSTACLE)
        if count_points:
            obstacle = self._enough_points(cell, obstacle, state.batch_size * gg)
        # index of channel 0 of the point's cell in the flattened (B, K, G, G) maps
        base = torch.div(cell, gg, rounding_mode="floor") * ((state.num_channels - 1) * gg) + cell
        flat = state.maps.view(-1)
        flat.scatter_reduce_(0, base + EXPLORED * gg, ok_f, reduce="amax")
        flat.scatter_reduce_(0, base + OBSTACLE * gg, obstacle, reduce="amax")
        for c, scores in per_category:
            values = scores.reshape(-1) * ok_f
            if count_points:
                values = self._enough_points(cell, values, state.batch_size * gg)
            flat.scatter_reduce_(0, base + (FIRST_CATEGORY + c) * gg, values, reduce="amax")

    def _enough_points(self, cell: torch.Tensor, values: torch.Tensor, size: int) -> torch.Tensor:
        """Zero the values of cells hit by fewer than ``min_points_per_cell`` points of this frame."""
        if self.cfg.min_points_per_cell <= 1:
            return values
        counts = torch.zeros(size, device=values.device).index_add_(0, cell, (values > 0).float())
        return values * (counts[cell] >= self.cfg.min_points_per_cell)

    def _move_agents(self, state: MapState, poses: torch.Tensor, act: torch.Tensor, reset: Array | None) -> None:
        """Store the new poses and draw each agent's path since its last pose into ``visited``."""
        prev = state.agent_cells_float()
        state.pose = torch.where(act[:, None], poses, state.pose)
        new = state.agent_cells_float()
        if reset is not None:
            prev = torch.where(state.batch_mask(reset)[:, None], new, prev)
        g = state.global_cells
        length = (new - prev).norm(dim=1)  # cells
        steps = min(int(math.ceil(float(length.max()) / PATH_SPACING_CELLS)) + 1, 4 * g)
        # samples at fixed distances along each path (so a batch draws what single runs draw)
        along = torch.arange(steps, device=state.device, dtype=new.dtype)[None] * PATH_SPACING_CELLS
        t = torch.where(length[:, None] > 0, (along / length[:, None].clamp_min(1e-9)).clamp(max=1.0),
                        torch.ones((), device=state.device))[..., None]
        path = (prev[:, None] + t * (new - prev)[:, None]).floor().long().clamp(0, g - 1)  # (B, S, 2)
        idx = torch.arange(state.batch_size, device=state.device)[:, None] * (g * g) + path[..., 0] * g + path[..., 1]
        state.visited.view(-1).index_fill_(0, idx[act].reshape(-1), 1.0)
