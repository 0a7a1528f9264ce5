"""A MobileNetV3-style encoder with an LR-ASPP segmentation head, in plain PyTorch.

The design is that of Howard et al., "Searching for MobileNetV3" (ICCV 2019): inverted
residual blocks (1x1 expansion, depthwise k x k, squeeze-and-excitation, 1x1 linear
projection), hard-swish in the later stages, and the "Lite Reduced Atrous Spatial Pyramid
Pooling" head, which gates 1x1 features of the deepest stage by a globally pooled
sigmoid branch and adds a classifier on shallower features. The blocks follow the paper's
MobileNetV3-Small table (its segmentation variant: the last stage keeps output stride 16
with a dilated depthwise conv instead of a fifth downsampling), scaled by a width
multiplier; ``input_downsample`` 2 runs it on the frame average-pooled to half size, as
the paper's Cityscapes results at half resolution do. At our 160x120 frames a goal object 3 m away spans 15-30 pixels, so the head
fuses strides 16 and 8 as the paper does, with an extra skip at stride 4 (``low_stride``)
that keeps small, far objects from vanishing in the coarse logits.

Input: RGB in [0, 1] (and, when ``in_depth``, depth divided by the far limit), (B, C, H, W).
Output: logits (B, num_classes, H, W), class 0 = background, class g + 1 = goal g
(:data:`objnav.sim.categories.GOAL_CATEGORIES` order).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

# MobileNetV3-Small (Howard et al. 2019, Table 2): kernel, expansion, out, SE, hard-swish, stride.
SMALL_BLOCKS: tuple[tuple[int, int, int, bool, bool, int], ...] = (
    (3, 16, 16, True, False, 2),
    (3, 72, 24, False, False, 2),
    (3, 88, 24, False, False, 1),
    (5, 96, 40, True, True, 2),
    (5, 240, 40, True, True, 1),
    (5, 240, 40, True, True, 1),
    (5, 120, 48, True, True, 1),
    (5, 144, 48, True, True, 1),
    (5, 288, 96, True, True, 2),
    (5, 576, 96, True, True, 1),
    (5, 576, 96, True, True, 1),
)
STEM_CHANNELS = 16
SE_REDUCTION = 4
CHANNEL_DIVISOR = 8  # channel counts rounded to multiples of this (the paper's _make_divisible)
HEAD_CHANNELS = 128  # LR-ASPP's 1x1 branch width
LAST_STAGE_DILATION = 2  # replaces the stride-32 downsampling (segmentation variant)


def make_divisible(value: float, divisor: int = CHANNEL_DIVISOR) -> int:
    """Round a scaled channel count to a multiple of ``divisor``, never below 90% of it."""
    out = max(divisor, int(value + divisor / 2) // divisor * divisor)
    return out + divisor if out < 0.9 * value else out


@dataclass(frozen=True)
class SegmenterArch:
    """What fixes the network's shape; stored in the weights file beside the state dict."""

    num_classes: int = 7
    in_depth: bool = False
    width: float = 1.0
    low_stride: int = 4  # 0: the paper's head (strides 16 and 8 only)
    input_downsample: int = 1  # average-pool the input by this factor first (the paper's half-resolution runs)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)

    @property
    def in_channels(self) -> int:
        return 3 + int(self.in_depth)


def _act(hard_swish: bool) -> nn.Module:
    return nn.Hardswish() if hard_swish else nn.ReLU()


class ConvBNAct(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 1, stride: int = 1, groups: int = 1, dilation: int = 1,
                 act: nn.Module | None = None) -> None:
        pad = (k - 1) // 2 * dilation
        layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, stride, pad, dilation=dilation, groups=groups, bias=False),
                                   nn.BatchNorm2d(cout)]
        if act is not None:
            layers.append(act)
        super().__init__(*layers)


class SqueezeExcite(nn.Module):
    """Channel gating by globally pooled features, hard-sigmoid as in MobileNetV3."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        mid = make_divisible(channels / SE_REDUCTION)
        self.reduce = nn.Conv2d(channels, mid, 1)
        self.expand = nn.Conv2d(mid, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s = F.adaptive_avg_pool2d(x, 1)
        s = F.hardsigmoid(self.expand(F.relu(self.reduce(s))))
        return x * s


class InvertedResidual(nn.Module):
    def __init__(self, cin: int, k: int, exp: int, cout: int, se: bool, hs: bool, stride: int, dilation: int) -> None:
        super().__init__()
        self.residual = stride == 1 and cin == cout
        layers: list[nn.Module] = []
        if exp != cin:
            layers.append(ConvBNAct(cin, exp, 1, act=_act(hs)))
        layers.append(ConvBNAct(exp, exp, k, stride if dilation == 1 else 1, groups=exp, dilation=dilation,
                                act=_act(hs)))
        if se:
            layers.append(SqueezeExcite(exp))
        layers.append(ConvBNAct(exp, cout, 1, act=None))
        self.block = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.block(x)
        return x + y if self.residual else y


class MobileNetV3LRASPP(nn.Module):
    """Encoder (MobileNetV3-Small blocks) + LR-ASPP head; logits at the input resolution."""

    def __init__(self, arch: SegmenterArch) -> None:
        super().__init__()
        self.arch = arch
        w = arch.width
        stem = make_divisible(STEM_CHANNELS * w)
        self.stem = ConvBNAct(arch.in_channels, stem, 3, 2, act=nn.Hardswish())
        blocks: list[nn.Module] = []
        cin, stride, dilation, taps = stem, 2, 1, {}
        for k, exp, out, se, hs, s in SMALL_BLOCKS:
            if s == 2 and stride == 16:  # keep output stride 16 (segmentation variant)
                s, dilation = 1, LAST_STAGE_DILATION
            if s == 2:
                taps[stride] = (len(blocks), cin)  # features entering a downsampling block
            cout = make_divisible(out * w)
            blocks.append(InvertedResidual(cin, k, make_divisible(exp * w), cout, se, hs, s, dilation))
            cin, stride = cout, stride * s
        self.blocks = nn.ModuleList(blocks)
        self._tap_at = {index: st for st, (index, _) in taps.items()}
        high = cin
        mid8 = taps[8][1]
        self.cbr = ConvBNAct(high, HEAD_CHANNELS, 1, act=nn.ReLU())
        self.scale = nn.Conv2d(high, HEAD_CHANNELS, 1)
        self.high_classifier = nn.Conv2d(HEAD_CHANNELS, arch.num_classes, 1)
        self.low_classifier = nn.Conv2d(mid8, arch.num_classes, 1)
        self.skip_classifier = None
        if arch.low_stride:
            if arch.low_stride not in taps:
                raise ValueError(f"low_stride must be one of {sorted(taps)} or 0, got {arch.low_stride}")
            self.skip_classifier = nn.Conv2d(taps[arch.low_stride][1], arch.num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        feats: dict[int, torch.Tensor] = {}
        if self.arch.input_downsample > 1:
            x = F.avg_pool2d(x, self.arch.input_downsample, ceil_mode=True)
        y = self.stem(x)
        for i, block in enumerate(self.blocks):
            if i in self._tap_at:
                feats[self._tap_at[i]] = y
            y = block(y)
        low8 = feats[8]
        gate = torch.sigmoid(self.scale(F.adaptive_avg_pool2d(y, 1)))
        high = self.cbr(y) * gate
        high = F.interpolate(high, size=low8.shape[-2:], mode="bilinear", align_corners=False)
        logits = self.high_classifier(high) + self.low_classifier(low8)
        if self.skip_classifier is not None:
            skip = feats[self.arch.low_stride]
            logits = F.interpolate(logits, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            logits = logits + self.skip_classifier(skip)
        return F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
