"""Segmenters: the ground-truth segmenter turns semantic ids into goal channels."""

import numpy as np
import pytest

from objnav.perception import GroundTruthSegmenter, coco_category_map, semantic_category_map
from objnav.sim.categories import category_id
from objnav.types import CameraIntrinsics, Observations


def _obs(semantic: np.ndarray | None, shape: tuple[int, int] = (4, 5)) -> Observations:
    h, w = shape
    return Observations(
        rgb=np.zeros((h, w, 3), np.uint8),
        depth=np.full((h, w), 2.0, np.float32),
        pose=np.zeros(3),
        goal=0,
        intrinsics=CameraIntrinsics.from_hfov(w, h, 79.0),
        semantic=semantic,
    )


def test_ground_truth_channels_follow_goal_indices() -> None:
    sem = np.full((4, 5), category_id("wall"), np.uint8)
    sem[0, 0] = category_id("chair")  # goal 0
    sem[1, 1:3] = category_id("tv")  # goal 5
    sem[3, 4] = category_id("bed")  # goal 3
    sem[2, 2] = category_id("dining table")  # a distractor: no channel
    masks = GroundTruthSegmenter().predict(_obs(sem))
    assert masks.shape == (6, 4, 5) and masks.dtype == bool
    assert masks.sum(axis=(1, 2)).tolist() == [1, 0, 0, 1, 0, 2]
    assert masks[0, 0, 0] and masks[5, 1, 1] and masks[5, 1, 2] and masks[3, 3, 4]
    assert not masks[:, 2, 2].any()


def test_batch_prediction_stacks() -> None:
    sem = np.zeros((4, 5), np.uint8)
    sem[2, 3] = category_id("toilet")
    batch = GroundTruthSegmenter().predict_batch([_obs(sem), _obs(np.zeros((4, 5), np.uint8))])
    assert tuple(batch.shape) == (2, 6, 4, 5)
    assert int(batch[0, 4].sum()) == 1 and int(batch[1].sum()) == 0


def test_missing_or_bad_semantics_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="semantic"):
        GroundTruthSegmenter().predict(_obs(None))
    with pytest.raises(ValueError, match="semantic id 200"):
        GroundTruthSegmenter().predict(_obs(np.full((4, 5), 200, np.uint8)))
    with pytest.raises(ValueError, match="'semantic' is"):
        GroundTruthSegmenter().predict(_obs(np.zeros((3, 5), np.uint8)))


def test_category_tables() -> None:
    coco = coco_category_map()
    assert [coco.channel_of(i) for i in (56, 57, 58, 59, 61, 62)] == [0, 1, 2, 3, 4, 5]
    assert coco.channel_of(60) == -1 and coco.channel_of(1000) == -1
    sem = semantic_category_map()
    assert sem.channel_of(category_id("potted plant")) == 2
    assert sem.channel_of(category_id("floor")) == -1
