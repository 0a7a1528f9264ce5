"""Settings of perception (section ``perception``): which segmenter, its weights, its training.

Kept free of torch so :mod:`objnav.config` can compose it without importing networks.
``kind``: "gt" reads the simulator's semantic image (the oracle, and the fast default for
experiments on ground truth), "learned" runs the segmenter trained on train-house renders
(:mod:`objnav.perception.learned`, weights from ``weights``), "maskrcnn" runs torchvision's
Mask R-CNN from a local weights file (optional extra ``objnav[maskrcnn]``). Training and
evaluation both build agents from this section; the oracle agent always uses "gt".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from objnav.devices import check_device_name
from objnav.config import AT_LEAST_ONE, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, Bounds, check_bounds

SECTION, TRAIN_SECTION = "perception", "perception.train"
PERCEPTION_KINDS = ("gt", "learned", "maskrcnn")
DEFAULT_LEARNED_WEIGHTS = "models/segmenter_cpu.pt"
# Mask R-CNN: detections below this score are dropped (SemExp's sem_pred_prob_thr is 0.9).
MASKRCNN_MIN_SCORE = 0.9
INPUT_DOWNSAMPLES = (1, 2, 4)
MIN_CROP_PX = 16
# The range of each numeric training setting (checked by SegmenterTrainConfig.validate).
TRAIN_BOUNDS = {
    "frames_per_house": AT_LEAST_ONE,
    "val_frames_per_house": AT_LEAST_ONE,
    "object_view_share": UNIT_INTERVAL,
    "object_view_min_m": POSITIVE,
    "width": POSITIVE,
    "crop_height": Bounds(MIN_CROP_PX),
    "crop_width": Bounds(MIN_CROP_PX),
    "epochs": AT_LEAST_ONE,
    "batch_size": AT_LEAST_ONE,
    "threads": AT_LEAST_ONE,
    "lr": POSITIVE,
    "weight_decay": NON_NEGATIVE,
    "class_weight_power": NON_NEGATIVE,
    "max_class_weight": AT_LEAST_ONE,
    "dice_weight": NON_NEGATIVE,
    "color_jitter": Bounds(0, 1, hi_open=True),
}


@dataclass
class SegmenterTrainConfig:
    """``objnav perception train``: renders of the train houses, the network, the optimiser.

    Frames: ``frames_per_house`` poses per train house (``val_frames_per_house`` per val
    house for the val loss and the report), a share ``object_view_share`` of them aimed at
    a goal object ``object_view_min_m``..``object_view_max_m`` away (the rest uniform
    over the navigable area, with a uniform heading) so the small categories are seen
    often enough. Network: width multiplier ``width``, ``in_depth`` adds depth as a fourth
    input channel, ``input_downsample`` 2 runs the encoder on the frame pooled to half size
    (output still at full size). At 160x120 on one CPU thread the cost is per-layer
    overhead more than arithmetic: full and half size cost about the same (11.9 vs 8.9 ms
    a frame, 0.30 vs 0.13 s a training batch, measured on this 2-core VM), so the default
    keeps full size, where a chair 3 m away still spans several stride-4 cells, and adds
    depth, which separates an object from the wall behind it. Loss: cross-entropy with
    class weights (inverse frequency to the power ``class_weight_power``, capped at ``max_class_weight``) plus ``dice_weight`` times the
    soft Dice loss of the goal classes (both for small tvs and toilets). Augmentation:
    random ``crop_height`` x ``crop_width`` crops (training cost), horizontal ``flip``,
    brightness/contrast ``color_jitter``. ``threads``: torch threads while training (1: on a loaded 2-core machine a second
    OpenMP thread spin-waits, and a training step cost 5 s of CPU instead of 0.3 s). ``device``:
    where the network trains (``cuda`` on a GPU; the renders and augmentation stay on the CPU).
    Not a setting of the result: a run may resume on another device, and the weights always
    load on the CPU.
    """

    frames_per_house: int = 240
    val_frames_per_house: int = 120
    object_view_share: float = 0.6
    object_view_min_m: float = 0.5
    object_view_max_m: float = 5.0
    width: float = 0.75
    in_depth: bool = True
    input_downsample: int = 1
    epochs: int = 20
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    class_weight_power: float = 0.5
    max_class_weight: float = 20.0
    dice_weight: float = 1.0
    crop_height: int = 96
    crop_width: int = 128
    flip: bool = True
    color_jitter: float = 0.2
    threads: int = 1
    device: str = "cpu"

    def validate(self) -> None:
        check_bounds(self, TRAIN_SECTION, TRAIN_BOUNDS)
        check_device_name(f"{TRAIN_SECTION}.device", self.device)
        if not self.object_view_min_m < self.object_view_max_m:
            raise ValueError(f"{TRAIN_SECTION}.object_view_min_m must be below object_view_max_m")
        if self.input_downsample not in INPUT_DOWNSAMPLES:
            raise ValueError(f"{TRAIN_SECTION}.input_downsample must be one of "
                             f"{', '.join(map(str, INPUT_DOWNSAMPLES))}, got {self.input_downsample}")


@dataclass
class PerceptionConfig:
    """Which segmenter the agents use (``kind``) and where its weights are (``weights``).

    ``weights``: a weights file of ``objnav perception train`` for "learned" (None: the
    committed :data:`DEFAULT_LEARNED_WEIGHTS`), a torchvision Mask R-CNN state dict for
    "maskrcnn" (required). ``maskrcnn_min_score``: detections below it are dropped.
    """

    kind: str = "gt"
    weights: str | None = None
    maskrcnn_min_score: float = MASKRCNN_MIN_SCORE
    train: SegmenterTrainConfig = field(default_factory=SegmenterTrainConfig)

    def validate(self) -> None:
        if self.kind not in PERCEPTION_KINDS:
            raise ValueError(f"perception.kind must be one of {', '.join(PERCEPTION_KINDS)}, got '{self.kind}'")
        if self.kind == "maskrcnn" and not self.weights:
            raise ValueError("perception.weights must name a local Mask R-CNN weights file when kind is 'maskrcnn'")
        check_bounds(self, SECTION, {"maskrcnn_min_score": UNIT_INTERVAL})
        self.train.validate()
