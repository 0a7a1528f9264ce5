"""Image augmentations of the policy input (paper Sec. III-B), batched on tensors.

Every augmentation maps a batch (B, C, S, S) of maps to (B, C, crop, crop): the encoder
always sees ``crop_size`` (the paper: 240 -> 208). Each sample gets its own draw and no
augmentation loops over samples in Python. Draws are split from their use so tests and
the DrQ update can fix them: ``params = aug.sample(batch, size, generator)`` then
``aug.apply(x, params)``; ``aug(x, generator)`` does both. When acting, every
augmentation is replaced by :func:`centre_crop` (the mean of the random shift).

Whatever the map transform, the action (a goal cell) is left as it is, as in the paper
and DrQ: the Q-function is asked to be invariant to it.
"""

from __future__ import annotations

import math
from typing import Callable, Protocol

import torch
import torch.nn.functional as F
from torch import Tensor

from objnav.agents.drq_config import AugmentationKind, DrqConfig
from objnav.config import choice


def centre_crop(x: Tensor, crop: int) -> Tensor:
    """Central crop x crop window of (B, C, S, S); ``S - crop`` must be even."""
    size = x.shape[-1]
    if (size - crop) % 2 or crop > size:
        raise ValueError(f"cannot centre-crop {size} to {crop} (need crop <= size, even difference)")
    lo = (size - crop) // 2
    return x[..., lo : lo + crop, lo : lo + crop]


class Augmentation(Protocol):
    crop: int

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor: ...

    def apply(self, x: Tensor, params: Tensor) -> Tensor: ...

    def __call__(self, x: Tensor, generator: torch.Generator | None = None) -> Tensor: ...


class _Base:
    """Shared ``__call__``: draw per-sample parameters on x's device, then apply them."""

    crop: int

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        raise NotImplementedError

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        raise NotImplementedError

    def __call__(self, x: Tensor, generator: torch.Generator | None = None) -> Tensor:
        params = self.sample(x.shape[0], x.shape[-1], generator)
        return self.apply(x, params.to(x.device))


def _uniform(shape: tuple[int, ...], generator: torch.Generator | None) -> Tensor:
    device = generator.device if generator is not None else torch.device("cpu")
    return torch.rand(shape, generator=generator, device=device)


class RandomShift(_Base):
    """Pad by ``pad`` repeating the border, then crop ``crop`` at a random offset.

    Params: (B, 2) long offsets (row, col) into the padded map, each in
    [0, S + 2 pad - crop]. Replicate padding followed by a crop is the same as reading
    rows/cols ``offset - pad + i`` clamped to the map, so the whole batch is one gather per
    axis: an exact integer translation, no interpolation (binary maps stay binary).
    """

    def __init__(self, pad: int, crop: int) -> None:
        self.pad, self.crop = pad, crop

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        span = size + 2 * self.pad - self.crop + 1
        if span <= 0:
            raise ValueError(f"crop {self.crop} exceeds padded size {size + 2 * self.pad}")
        return (_uniform((batch, 2), generator) * span).long().clamp_(max=span - 1)

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        b, c, size, _ = x.shape
        steps = torch.arange(self.crop, device=x.device)
        rows = (params[:, 0:1] - self.pad + steps).clamp(0, size - 1)  # (B, crop)
        cols = (params[:, 1:2] - self.pad + steps).clamp(0, size - 1)
        x = x.gather(2, rows[:, None, :, None].expand(b, c, self.crop, size))
        return x.gather(3, cols[:, None, None, :].expand(b, c, self.crop, self.crop))


class RandomFlip(_Base):
    """Flip each sample horizontally with probability p and, independently, vertically.

    Params: (B, 2) bool (horizontal, vertical). The paper's "flip horizontally or
    vertically with probability 0.1" is read as two standard flips of p = 0.1 composed.
    """

    def __init__(self, p: float, crop: int) -> None:
        self.p, self.crop = p, crop

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        return _uniform((batch, 2), generator) < self.p

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        x = centre_crop(x, self.crop)
        horizontal = params[:, 0].view(-1, 1, 1, 1)
        vertical = params[:, 1].view(-1, 1, 1, 1)
        x = torch.where(horizontal, x.flip(-1), x)
        return torch.where(vertical, x.flip(-2), x)


class RandomGrayscale(_Base):
    """With probability p, replace every channel of a sample by the mean over channels.

    The paper converts an RGB rendering of the semantic map to gray: where things are is
    kept, which category they are is lost. On our channel input the analogue is the
    channel mean broadcast back to all C channels (a rendering giving every channel the
    same colour weight): occupancy survives, the channel identity does not. The shape is
    kept so the encoder is unchanged. Params: (B,) bool.
    """

    def __init__(self, p: float, crop: int) -> None:
        self.p, self.crop = p, crop

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        return _uniform((batch,), generator) < self.p

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        x = centre_crop(x, self.crop)
        gray = x.mean(dim=1, keepdim=True).expand_as(x)
        return torch.where(params.view(-1, 1, 1, 1), gray, x)


class RandomRotate(_Base):
    """Rotate each sample about the map centre by a uniform angle in [-max, max] degrees.

    Params: (B,) angles in radians (positive = counter-clockwise as displayed, rows down).
    One ``grid_sample`` with nearest sampling (binary maps stay binary) reads the centre
    crop of the rotated map directly; cells rotated in from outside the map are 0
    (unexplored). With ``align_corners=False`` a zero angle is the exact centre crop.
    """

    def __init__(self, max_deg: float, crop: int) -> None:
        self.max_rad, self.crop = math.radians(max_deg), crop

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        return (2.0 * _uniform((batch,), generator) - 1.0) * self.max_rad

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        b, c, size, _ = x.shape
        if (size - self.crop) % 2:
            raise ValueError(f"cannot centre-crop {size} to {self.crop}")
        scale = self.crop / size  # output grid covers the centre crop of the input
        cos, sin = torch.cos(params) * scale, torch.sin(params) * scale
        zero = torch.zeros_like(cos)
        # Output (x right, y down) -> input point: with y down this samples at R(angle) p,
        # which turns the content counter-clockwise on screen.
        theta = torch.stack([torch.stack([cos, -sin, zero], -1), torch.stack([sin, cos, zero], -1)], 1)
        grid = F.affine_grid(theta.to(x.dtype), [b, c, self.crop, self.crop], align_corners=False)
        return F.grid_sample(x, grid, mode="nearest", padding_mode="zeros", align_corners=False)


class NoAugmentation(_Base):
    """The centre crop only (the training input equals the acting input). Params: (B,) zeros."""

    def __init__(self, crop: int) -> None:
        self.crop = crop

    def sample(self, batch: int, size: int, generator: torch.Generator | None = None) -> Tensor:
        return torch.zeros(batch)

    def apply(self, x: Tensor, params: Tensor) -> Tensor:
        return centre_crop(x, self.crop)


_REGISTRY: dict[AugmentationKind, Callable[[DrqConfig], Augmentation]] = {
    AugmentationKind.SHIFT: lambda cfg: RandomShift(cfg.shift_pad, cfg.crop_size),
    AugmentationKind.FLIP: lambda cfg: RandomFlip(cfg.flip_prob, cfg.crop_size),
    AugmentationKind.GRAYSCALE: lambda cfg: RandomGrayscale(cfg.grayscale_prob, cfg.crop_size),
    AugmentationKind.ROTATE: lambda cfg: RandomRotate(cfg.rotate_max_deg, cfg.crop_size),
    AugmentationKind.NONE: lambda cfg: NoAugmentation(cfg.crop_size),
}


def make_augmentation(name: AugmentationKind | str, cfg: DrqConfig) -> Augmentation:
    """The augmentation called ``name`` with ``cfg``'s settings."""
    return _REGISTRY[choice(AugmentationKind, name, "augmentation")](cfg)
