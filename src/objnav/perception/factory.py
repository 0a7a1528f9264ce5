"""The segmenter a :class:`~objnav.perception.config.PerceptionConfig` names.

Learned and Mask R-CNN segmenters are stateless between frames, so one loaded instance
per weights file (and its modification time) serves every agent of a process.
"""

from __future__ import annotations

import functools
from pathlib import Path

from objnav.perception.config import DEFAULT_LEARNED_WEIGHTS, PerceptionConfig
from objnav.perception.segmenter import GroundTruthSegmenter, Segmenter


def weights_path(cfg: PerceptionConfig) -> Path:
    """The weights file of ``cfg`` (the committed default for "learned" when none is named)."""
    return Path(cfg.weights or DEFAULT_LEARNED_WEIGHTS)


@functools.lru_cache(maxsize=4)
def _load(kind: str, path: str, mtime_ns: int, min_score: float) -> Segmenter:
    if kind == "learned":
        from objnav.perception.learned import LearnedSegmenter

        return LearnedSegmenter.from_file(path)
    from objnav.perception.maskrcnn import MaskRCNNSegmenter

    return MaskRCNNSegmenter.from_file(path, min_score)


def make_segmenter(cfg: PerceptionConfig) -> Segmenter:
    """"gt" -> :class:`GroundTruthSegmenter`; "learned" / "maskrcnn" -> loaded from ``weights``.

    Raises :class:`~objnav.perception.learned.WeightsError` (a ValueError) with a one-line
    reason for a missing or unreadable weights file.
    """
    cfg.validate()
    if cfg.kind == "gt":
        return GroundTruthSegmenter()
    path = weights_path(cfg)
    mtime = path.stat().st_mtime_ns if path.is_file() else -1
    return _load(cfg.kind, str(path), mtime, cfg.maskrcnn_min_score)


def check_segmenter(cfg: PerceptionConfig) -> None:
    """Load ``cfg``'s weights once and drop them: the same errors as :func:`make_segmenter`,
    without keeping the model in this process (a learner that only checks the file must
    not hold a 170 MB Mask R-CNN that its workers load for themselves)."""
    cfg.validate()
    if cfg.kind != "gt":
        path = weights_path(cfg)
        _load.__wrapped__(cfg.kind, str(path), -1, cfg.maskrcnn_min_score)

