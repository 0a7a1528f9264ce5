"""The learned segmenter: a MobileNetV3-LR-ASPP network trained on simulator renders.

A weights file (``objnav perception train``) is a plain dict read with
``torch.load(weights_only=True)``: format tag, the network's :class:`SegmenterArch`, the
state dict, the input scaling and the training record (settings, houses, val-loss
history; read back as a :class:`objnav.perception.records.TrainingRecord`). Users' own
weights load the same way, as long as they follow that layout.

Inference speed. At 160x120 on one CPU thread the network's cost is per-operator overhead
(about 130 small operators) more than arithmetic, so two things are done at load time and
first use, neither of which changes an output beyond float rounding:

* every BatchNorm is folded into its convolution (a fifth of the eager per-frame time);
* the whole frame -> scores computation (input scaling, network, softmax) is traced once
  per input shape into a frozen TorchScript graph (:class:`FrameGraphs`), which removes
  the Python dispatch of every module: about 40% of the per-frame time on this VM. The
  traced graph is checked against the eager module on the frame it was traced with; if
  tracing fails or the outputs differ by more than :data:`GRAPH_ATOL`, that shape runs
  eagerly (a warning says so once). ``torch.jit.optimize_for_inference`` (MKLDNN weight
  layout) was measured slower here, and ``torch.compile`` took two minutes to compile for
  no gain, so neither is used. TorchScript is deprecated in torch 2.13 (it still works;
  its deprecation warnings are silenced here, and the eager fallback covers its removal).
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from objnav.errors import UserError
from objnav.perception.network import ConvBNAct, MobileNetV3LRASPP, SegmenterArch
from objnav.perception.records import TrainingRecord
from objnav.perception.segmenter import Segmenter, semantic_category_map
from objnav.stored import FieldCheck, is_number
from objnav.types import Observations

WEIGHTS_FORMAT = "objnav-segmenter"
WEIGHTS_VERSION = 1
RGB_SCALE = 255.0
# A traced graph is used only if its scores match the eager module's this closely (scores
# are in [0, 1]; folding and graph fusion change them by ~1e-7).
GRAPH_ATOL = 1e-5
GRAPH_CACHE_SIZE = 4  # input shapes (batch, height, width, dtypes) with a graph kept
GRAPH_WARMUP_CALLS = 2  # TorchScript's profiling executor optimises a graph after these runs


class WeightsError(UserError, ValueError):
    """A weights file that is missing, unreadable or not a segmenter of this format."""


def network_input(rgb: np.ndarray | torch.Tensor, depth: np.ndarray | torch.Tensor | None,
                  depth_max_m: float) -> torch.Tensor:
    """(B, C, H, W) float input from (B, H, W, 3) uint8 RGB and optional (B, H, W) metres."""
    x = torch.as_tensor(rgb).permute(0, 3, 1, 2).float() / RGB_SCALE
    if depth is not None:
        d = torch.as_tensor(depth).float()[:, None] / depth_max_m
        x = torch.cat([x, d], dim=1)
    return x


def save_weights(path: Path | str, net: MobileNetV3LRASPP, depth_max_m: float, record: TrainingRecord) -> None:
    """Write a weights file atomically (fp32 state dict: a few MB)."""
    from objnav.fileio import atomic_path

    payload = {
        "format": WEIGHTS_FORMAT,
        "version": WEIGHTS_VERSION,
        "arch": net.arch.as_dict(),
        "depth_max_m": float(depth_max_m),
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "record": record.as_dict(),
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


def stored_fields(path: Path | str, payload: dict[str, Any]) -> tuple[float, TrainingRecord]:
    """The depth scale and training record of a weights payload, each field checked: a
    malformed one is a :class:`WeightsError` naming the file and the field."""
    check = FieldCheck(path, WeightsError)
    for field in ("arch", "state_dict"):
        if not isinstance(payload.get(field), dict):
            raise check.fail(field, "a mapping", payload.get(field))
    depth = payload.get("depth_max_m")
    if not is_number(depth) or not 0.0 < depth < math.inf:
        raise check.fail("depth_max_m", "a finite number of metres > 0", depth)
    record = payload.get("record")
    if record is None:
        return float(depth), TrainingRecord()
    if not isinstance(record, dict):
        raise check.fail("record", "a mapping", record)
    return float(depth), TrainingRecord.from_dict(record, check.at("record"))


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


class FrameScores(nn.Module):
    """Frames to goal scores in one module: scaling, network, softmax of the goal classes.

    ``rgb`` (B, H, W, 3) uint8 and ``depth`` (B, H, W) metres (unused without a depth
    input); returns (B, C, H, W) scores, channel g = goal g. One module, so that one traced
    graph covers the whole per-frame computation.
    """

    def __init__(self, net: MobileNetV3LRASPP, depth_max_m: float) -> None:
        super().__init__()
        self.net = net
        self.in_depth = net.arch.in_depth
        self.depth_max_m = depth_max_m

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        x = network_input(rgb, depth if self.in_depth else None, self.depth_max_m)
        return torch.softmax(self.net(x), dim=1)[:, 1:]


GraphKey = tuple[tuple[int, ...], torch.dtype, tuple[int, ...], torch.dtype]


class FrameGraphs:
    """Frozen TorchScript graphs of a :class:`FrameScores` module, one per input shape.

    A graph is traced on the first frames of a shape, frozen (constants inlined, convolution
    arithmetic folded) and checked against the eager module on those frames; a shape whose
    trace fails or differs runs eagerly. The last :data:`GRAPH_CACHE_SIZE` shapes are kept.
    """

    def __init__(self, module: FrameScores, enabled: bool = True) -> None:
        self.module = module.eval()
        self.enabled = enabled
        self._graphs: OrderedDict[GraphKey, Any] = OrderedDict()
        self._warned = False

    def __call__(self, rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        return self.runner(rgb, depth)(rgb, depth)

    def runner(self, rgb: torch.Tensor, depth: torch.Tensor) -> Any:
        """The graph (or the eager module) that frames like these run; built on first use."""
        if not self.enabled:
            return self.module
        key = (tuple(rgb.shape), rgb.dtype, tuple(depth.shape), depth.dtype)
        graph = self._graphs.get(key)
        if graph is None:
            graph = self._build(rgb, depth)
            self._graphs[key] = graph
            if len(self._graphs) > GRAPH_CACHE_SIZE:
                self._graphs.popitem(last=False)
        self._graphs.move_to_end(key)
        return graph

    def uses_graph(self, rgb: torch.Tensor, depth: torch.Tensor) -> bool:
        """Whether frames of this shape run a traced graph (builds it if needed)."""
        return self.runner(rgb, depth) is not self.module

    def _build(self, rgb: torch.Tensor, depth: torch.Tensor) -> Any:
        """The frozen graph for frames like these, or the eager module if it cannot be had."""
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")  # deprecation and tracer warnings of torch.jit
                graph = torch.jit.freeze(torch.jit.trace(self.module, (rgb, depth), check_trace=False))
            with torch.inference_mode():
                expected = self.module(rgb, depth)
                for _ in range(GRAPH_WARMUP_CALLS):
                    got = graph(rgb, depth)
            if got.shape != expected.shape or not torch.allclose(got, expected, rtol=0.0, atol=GRAPH_ATOL):
                raise ValueError(f"traced scores differ from eager by {float((got - expected).abs().max()):.2e}")
        except Exception as err:  # tracing can fail in many ways for a user's network
            if not self._warned:
                warnings.warn(f"segmenter: running eagerly, no traced graph ({type(err).__name__}: "
                              f"{str(err).strip().splitlines()[0][:160] if str(err).strip() else ''})", stacklevel=3)
                self._warned = True
            return self.module
        return graph


class LearnedSegmenter(Segmenter):
    """Per-goal scores in [0, 1] (the softmax of the goal classes) from RGB (+ depth)."""

    def __init__(self, net: MobileNetV3LRASPP, depth_max_m: float, record: TrainingRecord | None = None,
                 graph: bool = True) -> None:
        """``graph``: run traced, frozen graphs (:class:`FrameGraphs`); False runs eagerly."""
        self.category_map = semantic_category_map()
        self.net = fold_batchnorm(net.eval())
        self.arch = net.arch
        self.depth_max_m = depth_max_m
        self.record = TrainingRecord() if record is None else record
        if self.arch.num_classes != self.num_channels + 1:
            raise WeightsError(f"segmenter has {self.arch.num_classes} classes, expected {self.num_channels + 1} "
                               "(background + the goal categories)")
        self.graphs = FrameGraphs(FrameScores(self.net, depth_max_m), enabled=graph)

    @classmethod
    def from_file(cls, path: Path | str) -> "LearnedSegmenter":
        payload = load_weights(path)
        depth_max_m, record = stored_fields(path, payload)
        try:
            return cls(build_network(payload), depth_max_m, record)
        except WeightsError as err:
            raise WeightsError(f"{path}: {err}", file=path) from None

    def scores(self, rgb: np.ndarray | torch.Tensor, depth: np.ndarray | torch.Tensor | None) -> torch.Tensor:
        """(B, C, H, W) goal scores for a batch of (B, H, W, 3) uint8 frames and (B, H, W) depths.

        Numpy inputs are wrapped, not copied; ``depth`` may be None for a network without a
        depth input.
        """
        if self.arch.in_depth and depth is None:
            raise ValueError("segmenter: this network takes depth, got None")
        rgb_t = torch.as_tensor(rgb)
        depth_t = torch.as_tensor(depth) if depth is not None else rgb_t.new_zeros(rgb_t.shape[:3], dtype=torch.float32)
        with torch.inference_mode():
            return self.graphs(rgb_t, depth_t)

    def predict(self, obs: Observations) -> torch.Tensor:
        return self.scores(np.asarray(obs.rgb)[None], np.asarray(obs.depth, dtype=np.float32)[None])[0]

    def predict_batch(self, observations: Any) -> torch.Tensor:
        rgb = np.stack([np.asarray(o.rgb) for o in observations])
        depth = np.stack([np.asarray(o.depth, dtype=np.float32) for o in observations])
        return self.scores(rgb, depth)
