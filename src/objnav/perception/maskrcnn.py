"""The Mask R-CNN adapter (the paper's and SemExp's detector), behind ``objnav[maskrcnn]``.

SemExp runs detectron2's COCO Mask R-CNN, whose classes are COCO's 80 categories
numbered 0..79 without gaps: chair 56, couch 57, potted plant 58, bed 59, toilet 61,
tv 62 (its ``constants.coco_categories_mapping``; :func:`coco_category_map`).
torchvision's ``maskrcnn_resnet50_fpn`` numbers the same categories by their original
COCO ids, 1..90 with gaps and 0 for background: chair 62, couch 63, potted plant 64,
bed 65, toilet 70, tv 72 (:data:`TORCHVISION_COCO_IDS`). Taking one table for the other
would read broccoli (torchvision 56) as a chair. The adapter below runs torchvision's
model and converts its output with the torchvision table; :func:`detections_to_channels`
takes any table, so a detectron2 model's output converts with SemExp's.

The conversion is plain torch: per goal channel, the highest score of a detection of
that category whose mask (probability >= :data:`MASK_THRESHOLD`; the box when a
detector gives no masks) covers the pixel, for detections scoring at least
``min_score`` (SemExp: 0.9). Weights come from a local file (a state dict saved with
``torch.save(model.state_dict(), path)``), never from the network.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from objnav.perception.learned import RGB_SCALE, WeightsError
from objnav.perception.segmenter import CategoryMap, Segmenter
from objnav.sim.categories import GOAL_CATEGORIES
from objnav.types import Observations

# Original COCO category ids (torchvision's detection labels) of the goal categories.
TORCHVISION_COCO_IDS: dict[str, int] = {
    "chair": 62, "couch": 63, "potted plant": 64, "bed": 65, "toilet": 70, "tv": 72,
}
TORCHVISION_NUM_CLASSES = 91  # background + ids 1..90 (with gaps)
MASK_THRESHOLD = 0.5
EXTRA_HINT = "pip install 'objnav[maskrcnn]' (torchvision)"


def torchvision_category_map() -> CategoryMap:
    """torchvision's COCO labels -> goal channels."""
    return CategoryMap.from_pairs("torchvision-coco", {TORCHVISION_COCO_IDS[n]: g for g, n in enumerate(GOAL_CATEGORIES)})


def detections_to_channels(
    prediction: Mapping[str, torch.Tensor],
    category_map: CategoryMap,
    shape: tuple[int, int],
    min_score: float,
) -> torch.Tensor:
    """(C, H, W) float goal scores from one image's detections.

    ``prediction``: ``boxes`` (N, 4) x0, y0, x1, y1 pixels; ``labels`` (N,) int;
    ``scores`` (N,); optional ``masks`` (N, 1, H, W) or (N, H, W) probabilities.
    """
    h, w = shape
    out = torch.zeros(category_map.num_channels, h, w)
    labels = torch.as_tensor(prediction["labels"]).long().reshape(-1)
    scores = torch.as_tensor(prediction["scores"]).float().reshape(-1)
    if labels.numel() == 0:
        return out
    lut = torch.as_tensor(category_map.lut)
    inside = (labels >= 0) & (labels < len(lut))
    channel = torch.full_like(labels, -1)
    channel[inside] = lut[labels[inside]]
    keep = (channel >= 0) & (scores >= min_score)
    if not keep.any():
        return out
    masks = prediction.get("masks")
    if masks is not None:
        m = torch.as_tensor(masks).float()
        m = (m.reshape(m.shape[0], *m.shape[-2:]) >= MASK_THRESHOLD)[keep]
    else:
        m = boxes_to_masks(torch.as_tensor(prediction["boxes"]).float()[keep], h, w)
    if tuple(m.shape[-2:]) != (h, w):
        raise ValueError(f"detections_to_channels: masks are {tuple(m.shape[-2:])}, the image is {(h, w)}")
    for ch, score, mask in zip(channel[keep].tolist(), scores[keep], m):
        out[ch] = torch.where(mask, torch.maximum(out[ch], score), out[ch])
    return out


def boxes_to_masks(boxes: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """(N, H, W) bool: the pixels whose centres lie inside each box."""
    ys = torch.arange(h, dtype=torch.float32)[:, None] + 0.5
    xs = torch.arange(w, dtype=torch.float32)[None, :] + 0.5
    x0, y0, x1, y1 = (boxes[:, i, None, None] for i in range(4))
    return (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)


def torchvision_problem() -> str | None:
    """None when torchvision imports; else why not (for errors and test skips)."""
    try:
        import torchvision  # noqa: F401
        from torchvision.models.detection import maskrcnn_resnet50_fpn  # noqa: F401
    except Exception as err:  # a missing package, or a build that does not match torch
        return f"torchvision does not import ({type(err).__name__}: {str(err).splitlines()[0][:120] if str(err) else ''})"
    return None


class MaskRCNNSegmenter(Segmenter):
    """torchvision's Mask R-CNN (ResNet-50 FPN, COCO) from a local state dict."""

    def __init__(self, model: torch.nn.Module, min_score: float) -> None:
        self.category_map = torchvision_category_map()
        self.model = model.eval()
        self.min_score = min_score

    @classmethod
    def from_file(cls, path: Path | str, min_score: float) -> "MaskRCNNSegmenter":
        problem = torchvision_problem()
        if problem is not None:
            raise WeightsError(f"perception.kind 'maskrcnn' needs the optional extra: {EXTRA_HINT}; {problem}")
        from torchvision.models.detection import maskrcnn_resnet50_fpn

        path = Path(path)
        if not path.is_file():
            raise WeightsError(f"{path}: Mask R-CNN weights file not found")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            model = maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=TORCHVISION_NUM_CLASSES)
            model.load_state_dict(state)
        except Exception as err:
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise WeightsError(f"{path}: not a torchvision Mask R-CNN state dict ({reason[:160]})") from None
        return cls(model, min_score)

    def predict_batch(self, observations: Sequence[Observations]) -> torch.Tensor:
        images = [torch.as_tensor(np.asarray(o.rgb)).permute(2, 0, 1).float() / RGB_SCALE for o in observations]
        with torch.inference_mode():
            outputs = self.model(images)
        return torch.stack([detections_to_channels(p, self.category_map, tuple(img.shape[-2:]), self.min_score)
                            for p, img in zip(outputs, images)])

    def predict(self, obs: Observations) -> torch.Tensor:
        return self.predict_batch([obs])[0]
