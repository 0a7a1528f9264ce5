"""The learned segmenter: a MobileNetV3-LR-ASPP network trained on simulator renders.

A weights file (``objnav perception train``) is a plain dict read with
``torch.load(weights_only=True)``: format tag, the network's :class:`SegmenterArch`, the
state dict, the input scaling and the training record (settings, houses, val-loss
history). Users' own weights load the same way, as long as they follow that layout. At
load time every BatchNorm is folded into its convolution, which saves a fifth of the
per-frame time on one thread and changes no output beyond float rounding.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from objnav.perception.network import ConvBNAct, MobileNetV3LRASPP, SegmenterArch
from objnav.perception.segmenter import Segmenter, semantic_category_map
from objnav.types import Observations

WEIGHTS_FORMAT = "objnav-segmenter"
WEIGHTS_VERSION = 1
RGB_SCALE = 255.0


class WeightsError(ValueError):
    """A weights file that is missing, unreadable or not a segmenter of this format."""


def network_input(rgb: np.ndarray | torch.Tensor, depth: np.ndarray | torch.Tensor | None,
                  depth_max_m: float) -> torch.Tensor:
    """(B, C, H, W) float input from (B, H, W, 3) uint8 RGB and optional (B, H, W) metres."""
    x = torch.as_tensor(rgb).permute(0, 3, 1, 2).float() / RGB_SCALE
    if depth is not None:
        d = torch.as_tensor(depth).float()[:, None] / depth_max_m
        x = torch.cat([x, d], dim=1)
    return x


def save_weights(path: Path | str, net: MobileNetV3LRASPP, depth_max_m: float, record: dict[str, Any]) -> None:
    """Write a weights file atomically (fp32 state dict: a few MB)."""
    from objnav.fileio import atomic_path

    payload = {
        "format": WEIGHTS_FORMAT,
        "version": WEIGHTS_VERSION,
        "arch": net.arch.as_dict(),
        "depth_max_m": float(depth_max_m),
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "record": record,
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_weights(path: Path | str) -> dict[str, Any]:
    """Read and check a weights file; :class:`WeightsError` with a one-line reason otherwise."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: segmenter weights file not found (make one with 'objnav perception train')")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or foreign file
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise WeightsError(f"{path}: not a readable segmenter weights file ({reason[:160]})") from None
    if not isinstance(payload, dict) or payload.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"{path}: not an objnav segmenter weights file (no format '{WEIGHTS_FORMAT}')")
    if payload.get("version") != WEIGHTS_VERSION:
        raise WeightsError(f"{path}: segmenter weights version {payload.get('version')}, expected {WEIGHTS_VERSION}")
    return payload


def build_network(payload: dict[str, Any]) -> MobileNetV3LRASPP:
    """The network of a weights payload, in eval mode, state loaded strictly."""
    try:
        arch = SegmenterArch(**payload["arch"])
        net = MobileNetV3LRASPP(arch)
        net.load_state_dict(payload["state_dict"], strict=True)
    except (KeyError, TypeError, RuntimeError, ValueError) as err:
        reason = str(err).strip().splitlines()[0]
        raise WeightsError(f"segmenter weights do not fit the network ({reason[:160]})") from None
    return net.eval()


def fold_batchnorm(net: nn.Module) -> nn.Module:
    """Fold each eval-mode BatchNorm into the convolution before it (in place)."""
    for module in net.modules():
        if isinstance(module, ConvBNAct) and isinstance(module[1], nn.BatchNorm2d):
            module[0] = fuse_conv_bn_eval(module[0], module[1])
            module[1] = nn.Identity()
    return net


class LearnedSegmenter(Segmenter):
    """Per-goal scores in [0, 1] (the softmax of the goal classes) from RGB (+ depth)."""

    def __init__(self, net: MobileNetV3LRASPP, depth_max_m: float, record: dict[str, Any] | None = None) -> None:
        self.category_map = semantic_category_map()
        self.net = fold_batchnorm(net.eval())
        self.arch = net.arch
        self.depth_max_m = depth_max_m
        self.record = record or {}
        if self.arch.num_classes != self.num_channels + 1:
            raise WeightsError(f"segmenter has {self.arch.num_classes} classes, expected {self.num_channels + 1} "
                               "(background + the goal categories)")

    @classmethod
    def from_file(cls, path: Path | str) -> "LearnedSegmenter":
        payload = load_weights(path)
        try:
            return cls(build_network(payload), float(payload["depth_max_m"]), payload.get("record"))
        except WeightsError as err:
            raise WeightsError(f"{path}: {err}") from None

    def scores(self, rgb: np.ndarray | torch.Tensor, depth: np.ndarray | torch.Tensor | None) -> torch.Tensor:
        """(B, C, H, W) goal scores for a batch of frames."""
        x = network_input(rgb, depth if self.arch.in_depth else None, self.depth_max_m)
        with torch.inference_mode():
            return torch.softmax(self.net(x), dim=1)[:, 1:]

    def predict(self, obs: Observations) -> torch.Tensor:
        return self.scores(np.asarray(obs.rgb)[None], np.asarray(obs.depth)[None])[0]

    def predict_batch(self, observations: Any) -> torch.Tensor:
        rgb = np.stack([np.asarray(o.rgb) for o in observations])
        depth = np.stack([np.asarray(o.depth) for o in observations])
        return self.scores(rgb, depth)
