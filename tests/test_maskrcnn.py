"""The Mask R-CNN adapter: COCO id tables and the conversion of detections into goal channels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.perception.learned import WeightsError
from objnav.perception.maskrcnn import (
    MaskRCNNSegmenter, boxes_to_masks, detections_to_channels, torchvision_category_map, torchvision_problem,
)
from objnav.perception.segmenter import coco_category_map
from objnav.sim.categories import GOAL_CATEGORIES

# torchvision's COCO_V1 category names, indexed by label id (0 background, "N/A" gaps), for
# the ids this test touches; the full list is torchvision.models.detection's _COCO_CATEGORIES.
TORCHVISION_NAMES = {56: "broccoli", 62: "chair", 63: "couch", 64: "potted plant", 65: "bed", 67: "dining table",
                     70: "toilet", 72: "tv"}
# detectron2's contiguous COCO ids (SemExp's coco_categories_mapping keys) of the same names.
DETECTRON2_NAMES = {50: "broccoli", 56: "chair", 57: "couch", 58: "potted plant", 59: "bed", 60: "dining table",
                    61: "toilet", 62: "tv"}
H, W = 20, 30


def test_both_coco_tables_map_the_same_names_to_goal_channels() -> None:
    for table, names in ((torchvision_category_map(), TORCHVISION_NAMES), (coco_category_map(), DETECTRON2_NAMES)):
        for label, name in names.items():
            expected = GOAL_CATEGORIES.index(name) if name in GOAL_CATEGORIES else -1
            assert table.channel_of(label) == expected, (table.name, label, name)
    # The classic slip: torchvision's 56 is broccoli, not SemExp's chair.
    assert torchvision_category_map().channel_of(56) == -1 and coco_category_map().channel_of(56) == 0


def _mask(r0: int, r1: int, c0: int, c1: int, p: float = 0.9) -> torch.Tensor:
    m = torch.zeros(1, H, W)
    m[0, r0:r1, c0:c1] = p
    return m


def test_hand_made_prediction_becomes_goal_channels() -> None:
    prediction = {
        "boxes": torch.tensor([[0, 0, 10, 10], [12, 2, 20, 8], [0, 0, 30, 20], [5, 5, 15, 15], [20, 10, 30, 20],
                               [2, 2, 8, 8]], dtype=torch.float32),
        "labels": torch.tensor([62, 72, 67, 56, 63, 62]),
        "scores": torch.tensor([0.95, 0.97, 0.99, 0.99, 0.5, 0.92]),
        "masks": torch.stack([
            _mask(0, 10, 0, 10),          # chair 0.95
            _mask(2, 8, 12, 20),          # tv 0.97
            _mask(0, 20, 0, 30),          # dining table: no goal channel
            _mask(5, 15, 5, 15),          # broccoli (56): no goal channel
            _mask(10, 20, 20, 30),        # couch below the score threshold
            _mask(2, 8, 2, 8, p=0.4),     # chair whose mask is below the mask threshold
        ]),
    }
    out = detections_to_channels(prediction, torchvision_category_map(), (H, W), min_score=0.9)
    chair, couch, tv = (GOAL_CATEGORIES.index(n) for n in ("chair", "couch", "tv"))
    expected = torch.zeros(len(GOAL_CATEGORIES), H, W)
    expected[chair, 0:10, 0:10] = 0.95
    expected[tv, 2:8, 12:20] = 0.97
    assert torch.equal(out, expected)
    assert couch not in torch.nonzero(out.flatten(1).amax(1)).flatten().tolist()


def test_overlapping_detections_keep_the_best_score_and_boxes_stand_in_for_masks() -> None:
    prediction = {
        "boxes": torch.tensor([[0.0, 0.0, 4.0, 3.0], [2.0, 1.0, 6.0, 5.0]]),
        "labels": torch.tensor([65, 65]),
        "scores": torch.tensor([0.91, 0.96]),
    }
    out = detections_to_channels(prediction, torchvision_category_map(), (H, W), min_score=0.9)
    bed = GOAL_CATEGORIES.index("bed")
    expected = torch.zeros(H, W)
    expected[0:3, 0:4] = 0.91
    expected[1:5, 2:6] = 0.96
    assert torch.allclose(out[bed], expected) and float(out.sum()) == pytest.approx(float(expected.sum()))
    assert boxes_to_masks(torch.tensor([[0.0, 0.0, 2.0, 1.0]]), 3, 3)[0].sum() == 2
    empty = {"boxes": torch.zeros(0, 4), "labels": torch.zeros(0, dtype=torch.long), "scores": torch.zeros(0)}
    assert not detections_to_channels(empty, torchvision_category_map(), (H, W), 0.9).any()


TORCHVISION_PROBLEM = torchvision_problem()


def test_missing_extra_or_weights_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(WeightsError) as err:
        MaskRCNNSegmenter.from_file(tmp_path / "none.pth", 0.9)
    expected = "objnav[maskrcnn]" if TORCHVISION_PROBLEM else "not found"
    assert "\n" not in str(err.value) and expected in str(err.value)


@pytest.mark.skipif(TORCHVISION_PROBLEM is not None,
                    reason=f"optional extra objnav[maskrcnn] not usable here: {TORCHVISION_PROBLEM}")
def test_maskrcnn_loads_local_weights_and_predicts(tmp_path: Path) -> None:
    from torchvision.models.detection import maskrcnn_resnet50_fpn

    torch.manual_seed(0)
    model = maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=91)
    path = tmp_path / "maskrcnn.pth"
    torch.save(model.state_dict(), path)
    seg = MaskRCNNSegmenter.from_file(path, 0.0)
    from objnav.types import CameraIntrinsics, Observations

    obs = Observations(rgb=np.zeros((64, 80, 3), np.uint8), depth=np.ones((64, 80), np.float32), pose=np.zeros(3),
                       goal=0, intrinsics=CameraIntrinsics.from_hfov(80, 64, 79.0))
    out = seg.predict(obs)
    assert tuple(out.shape) == (len(GOAL_CATEGORIES), 64, 80) and float(out.min()) >= 0 and float(out.max()) <= 1
