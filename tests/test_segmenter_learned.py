"""The learned segmenter: output contract, weights files, training determinism, metrics."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.perception.config import PerceptionConfig, SegmenterTrainConfig
from objnav.perception.evaluation import MIN_BLOB_PIXELS, CategoryStats, evaluate, frame_stats, has_false_blob
from objnav.perception.factory import make_segmenter
from objnav.perception.learned import LearnedSegmenter, WeightsError, load_weights, save_weights
from objnav.perception.network import MobileNetV3LRASPP, SegmenterArch
from objnav.perception.records import TrainingRecord
from objnav.perception.renders import FrameSet, goal_labels
from objnav.perception.segmenter import GroundTruthSegmenter
from objnav.perception.training import class_weights, segmentation_loss, train_segmenter
from objnav.sim.categories import GOAL_CATEGORIES, NUM_GOALS, category_id
from objnav.types import CameraIntrinsics, Observations
from segmenter_helpers import H, W, random_frame

pytestmark = pytest.mark.usefixtures("one_thread")


def _segmenter(seed: int = 0, in_depth: bool = False) -> LearnedSegmenter:
    torch.manual_seed(seed)
    return LearnedSegmenter(MobileNetV3LRASPP(SegmenterArch(in_depth=in_depth, width=0.5)), 5.0)


def test_output_contract_shape_range_and_channel_order() -> None:
    rng = np.random.default_rng(0)
    seg = _segmenter(in_depth=True)
    scores = seg.predict(random_frame(rng))
    assert tuple(scores.shape) == (NUM_GOALS, H, W) and scores.dtype == torch.float32
    assert float(scores.min()) >= 0.0 and float(scores.max()) <= 1.0
    assert float(scores.sum(0).max()) <= 1.0 + 1e-5  # goal scores are a softmax share with background
    batch = seg.predict_batch([random_frame(rng), random_frame(rng)])
    assert tuple(batch.shape) == (2, NUM_GOALS, H, W)
    # Network class g + 1 is output channel g (goal g of GOAL_CATEGORIES): make class "toilet" win.
    toilet = GOAL_CATEGORIES.index("toilet")
    net = MobileNetV3LRASPP(SegmenterArch(width=0.5))
    with torch.no_grad():
        for head in (net.high_classifier, net.low_classifier, net.skip_classifier):
            head.weight.zero_()
            head.bias.zero_()
        net.high_classifier.bias[toilet + 1] = 20.0
    out = LearnedSegmenter(net, 5.0).predict(random_frame(rng))
    assert torch.all(out[toilet] > 0.99) and float(out[[g for g in range(NUM_GOALS) if g != toilet]].max()) < 0.01
    assert seg.category_map.channel_of(category_id("toilet")) == toilet


def test_weights_round_trip_and_batchnorm_folding(tmp_path: Path) -> None:
    torch.manual_seed(1)
    net = MobileNetV3LRASPP(SegmenterArch(width=0.5))
    net.train()
    net(torch.rand(4, 3, H, W))  # move BatchNorm statistics off their initial values
    net.eval()
    path = tmp_path / "seg.pt"
    save_weights(path, net, 5.0, TrainingRecord(extra={"note": "test"}))
    loaded = LearnedSegmenter.from_file(path)
    assert loaded.record == TrainingRecord(extra={"note": "test"}) and load_weights(path)["arch"]["width"] == 0.5
    assert load_weights(path)["record"] == {"note": "test"}  # a user's own fields, stored as given
    x = torch.rand(2, 3, H, W)
    with torch.inference_mode():
        expected = torch.softmax(net(x), 1)[:, 1:]
        got = torch.softmax(loaded.net(x), 1)[:, 1:]
    assert torch.allclose(expected, got, atol=1e-5)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in loaded.net.modules())


def test_missing_or_corrupt_weights_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(WeightsError, match="not found") as missing:
        LearnedSegmenter.from_file(tmp_path / "none.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x00garbage" * 50)
    with pytest.raises(WeightsError, match="not a readable segmenter weights file") as bad:
        LearnedSegmenter.from_file(corrupt)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(WeightsError, match="not an objnav segmenter"):
        LearnedSegmenter.from_file(foreign)
    for err in (missing.value, bad.value):
        assert "\n" not in str(err) and "weights_only=False" not in str(err)
    with pytest.raises(WeightsError, match="not found"):
        make_segmenter(PerceptionConfig(kind="learned", weights=str(tmp_path / "none.pt")))
    assert isinstance(make_segmenter(PerceptionConfig()), GroundTruthSegmenter)


def test_perception_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="perception.kind"):
        PerceptionConfig(kind="oracle").validate()
    with pytest.raises(ValueError, match="Mask R-CNN weights"):
        PerceptionConfig(kind="maskrcnn").validate()
    from objnav.config import ConfigError
    from objnav.train.config import load_config

    assert load_config("cpu", overrides=["perception.kind=learned"]).perception.kind == "learned"
    with pytest.raises(ConfigError, match="perception.train.nope"):
        load_config("cpu", overrides=["perception.train.nope=1"])


def _frames(n: int, seed: int) -> FrameSet:
    """Synthetic frames: a bright square of class (i % 6) + 1 on a dark background."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 60, (n, H, W, 3), dtype=np.uint8)
    labels = np.zeros((n, H, W), np.uint8)
    for i in range(n):
        r, c = rng.integers(0, H - 16), rng.integers(0, W - 16)
        labels[i, r:r + 16, c:c + 16] = i % NUM_GOALS + 1
        rgb[i, r:r + 16, c:c + 16] = 40 * (i % NUM_GOALS) + 30
    depth = np.full((n, H, W), 2.0, np.float16)
    return FrameSet(rgb, depth, labels, None, np.zeros(n, np.int32), ("synthetic",), 5.0)


def test_training_is_deterministic_and_resumes_exactly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import objnav.perception.training as training

    tcfg = replace(SegmenterTrainConfig(), width=0.5, epochs=2, batch_size=4, crop_height=32, crop_width=48)
    train, val = _frames(8, 0), _frames(4, 1)
    full = train_segmenter(train, val, tcfg, tmp_path / "full.pt", seed=5, progress=False)
    assert not (tmp_path / "full.pt.partial.pt").exists()  # a finished run removes its partial state
    assert (tmp_path / "full.curve.csv").read_text().count("\n") == 3 and (tmp_path / "full.curve.png").is_file()
    real = training.write_curve

    def crash_after_first_epoch(*args, **kw):
        real(*args, **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "write_curve", crash_after_first_epoch)
    with pytest.raises(KeyboardInterrupt):
        train_segmenter(train, val, tcfg, tmp_path / "cut.pt", seed=5, progress=False)
    monkeypatch.setattr(training, "write_curve", real)
    assert (tmp_path / "cut.pt.partial.pt").is_file() and not (tmp_path / "cut.pt").exists()
    with pytest.raises(ValueError, match="other settings"):
        train_segmenter(train, val, replace(tcfg, lr=1e-3), tmp_path / "cut.pt", seed=5, progress=False)
    resumed = train_segmenter(train, val, tcfg, tmp_path / "cut.pt", seed=5, progress=False)
    # Same seed, interrupted and resumed: the same curve and bit-identical weights.
    assert [r.val_loss for r in resumed.history] == [r.val_loss for r in full.history]
    sa = load_weights(tmp_path / "full.pt")["state_dict"]
    sb = load_weights(tmp_path / "cut.pt")["state_dict"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU here: the segmenter's GPU training is checked "
                    "where there is one")
def test_training_on_a_gpu_learns_what_the_cpu_run_learns(tmp_path: Path) -> None:
    """perception.train.device=cuda: the same initialisation and draws (made on the CPU), so
    the curve follows the CPU run's up to the GPU's float arithmetic (TF32 convolutions), and
    the weights file loads on the CPU."""
    tcfg = replace(SegmenterTrainConfig(), width=0.5, epochs=2, batch_size=4, crop_height=32, crop_width=48)
    train, val = _frames(8, 0), _frames(4, 1)
    cpu = train_segmenter(train, val, tcfg, tmp_path / "cpu.pt", seed=5, progress=False)
    gpu = train_segmenter(train, val, replace(tcfg, device="cuda"), tmp_path / "gpu.pt", seed=5,
                          progress=False)
    assert gpu.device == "cuda" and gpu.train == cpu.train
    assert [r.val_loss for r in gpu.history] == pytest.approx([r.val_loss for r in cpu.history], rel=0.05)
    state = load_weights(tmp_path / "gpu.pt")["state_dict"]
    assert all(t.device.type == "cpu" for t in state.values())


def test_class_weights_and_loss() -> None:
    labels = np.zeros((1, 10, 10), np.uint8)
    labels[0, :1, :4] = 1  # 4% chair
    labels[0, 1, :1] = 5  # 1% toilet
    w = class_weights(labels, power=0.5, cap=8.0).numpy()
    freq = np.maximum(np.bincount(labels.ravel(), minlength=7) / 100.0, 1e-6)
    assert w[0] == pytest.approx(1.0)
    assert w[1] == pytest.approx((freq[0] / 0.04) ** 0.5)
    assert w[5] == pytest.approx(min(8.0, (freq[0] / 0.01) ** 0.5))
    assert w[2] == pytest.approx(8.0)  # absent classes are capped
    y = torch.as_tensor(labels.astype(np.int64))
    perfect = torch.nn.functional.one_hot(y, 7).permute(0, 3, 1, 2).float() * 40.0
    assert float(segmentation_loss(perfect, y, torch.as_tensor(w), 1.0)) < 0.3  # only absent-class dice
    wrong = torch.roll(perfect, 1, dims=1)
    assert float(segmentation_loss(wrong, y, torch.as_tensor(w), 1.0)) > 10.0


def test_goal_labels_follow_goal_order() -> None:
    sem = np.array([[category_id("chair"), category_id("tv"), category_id("wall"), category_id("sink")]], np.uint8)
    assert goal_labels(sem).tolist() == [[1, 6, 0, 0]]


class _FixedMasks(GroundTruthSegmenter):
    """Returns the same hand-made masks for every frame, so ``evaluate`` scores known pixels."""

    def __init__(self, masks: np.ndarray) -> None:
        super().__init__()
        self.masks = masks

    def predict(self, obs: Observations) -> np.ndarray:
        return self.masks.astype(np.float32)


def test_metrics_on_hand_made_frames() -> None:
    labels = np.zeros((30, 40), np.uint8)
    instance = np.zeros((30, 40), np.int32)
    labels[5:15, 5:15] = 1  # chair instance 7 at 2.5 m: 100 pixels
    instance[5:15, 5:15] = 7
    labels[20:25, 30:35] = 1  # chair instance 8 at 4.5 m: 25 pixels
    instance[20:25, 30:35] = 8
    depth = np.full((30, 40), 2.5, np.float32)
    depth[20:25, 30:35] = 4.5
    pred = np.zeros((NUM_GOALS, 30, 40), bool)
    pred[0, 5:10, 5:15] = True  # half of instance 7: detected (>= 30%)
    pred[0, 20:21, 30:32] = True  # 2 of 25 pixels of instance 8: missed
    pred[5, 0:4, 30:36] = True  # a 24-pixel tv blob on nothing: a confident false positive
    semantic = np.full((30, 40), category_id("wall"), np.uint8)
    semantic[0:4, 30:34] = category_id("monitor")  # 16 of the false tv's 24 pixels on a monitor, 8 on the wall
    stats = [CategoryStats() for _ in GOAL_CATEGORIES]
    frame_stats(stats, pred, labels, instance, depth, far_m=4.999, semantic=semantic)
    chair, tv = stats[0].summary(1), stats[5].summary(1)
    assert tv.fp_sources == pytest.approx({"monitor": 16 / 24, "wall": 8 / 24}) and chair.fp_sources == {}
    assert stats[0].tp == 52 and stats[0].fn == 73 and stats[0].fp == 0
    assert chair.near_views == 1 and chair.near_recall == 1.0
    assert chair.views_by_distance == (0, 0, 1, 0, 1, 0) and chair.recall_by_distance[4] == 0.0
    assert tv.fp_frame_share == 1.0 and not tv.passes and chair.fp_frame_share == 0.0
    # The ratios the report prints, from the counts above: chair 52 tp, 0 fp, 73 fn of 100 + 25 true pixels.
    assert chair.iou == pytest.approx(52 / 125)  # tp / (tp + fp + fn) = 52 / (52 + 0 + 73)
    assert chair.precision == 1.0  # tp / (tp + fp) = 52 / 52: every predicted chair pixel is a chair
    assert chair.recall == pytest.approx(52 / 125)  # tp / (tp + fn) = 52 / 125
    # Instance 7 (2.5 m, bin [2, 3)): 50 of 100 pixels >= 30%, detected; instance 8 (4.5 m, bin [4, 5)): 2 of 25.
    assert chair.recall_by_distance == (None, None, 1.0, None, 0.0, None)
    assert chair.passes  # near recall 1 of 1 >= 0.7 and 0 of 1 frames with a false blob <= 10%
    assert stats[5].tp == 0 and stats[5].fp == 24 and stats[5].fn == 0  # 4 x 6 tv pixels, no true tv
    assert tv.iou == 0.0 and tv.precision == 0.0  # 0 / (0 + 24 + 0) and 0 / (0 + 24)
    assert tv.near_views == 0 and math.isnan(tv.near_recall)  # no tv to see: recall undefined, not 1
    # Pooled over the goal categories: sum tp / sum (tp + fp + fn) = 52 / (125 + 24), only chair
    # and tv have pixels; the mean of the six per-category IoUs, (52 / 125 + 5 * 0) / 6, differs.
    frames = FrameSet(np.zeros((1, 30, 40, 3), np.uint8), depth[None].astype(np.float16), labels[None], instance[None],
                      np.zeros(1, np.int32), ("hand",), 5.0, semantic[None])  # 5 m depth limit: far_m = 4.999 as above
    metrics = evaluate(_FixedMasks(pred), frames, CameraIntrinsics.from_hfov(40, 30, 79.0), min_score=0.5)
    assert metrics.pooled_iou == pytest.approx(52 / 149)
    assert metrics.mean_iou == pytest.approx(52 / 125 / 6)
    assert metrics.categories["chair"].iou == pytest.approx(52 / 125) and not metrics.all_pass
    assert metrics.as_dict()["categories"]["chair"] == chair.as_dict()  # one frame: the same counts as above
    small = np.zeros((MIN_BLOB_PIXELS, MIN_BLOB_PIXELS), bool)
    small[0, : MIN_BLOB_PIXELS - 1] = True  # one pixel short of a blob
    assert not has_false_blob(small, np.zeros_like(small))
    blob = np.zeros((10, 10), bool)
    blob[2:7, 2:7] = True
    truth = np.zeros((10, 10), bool)
    truth[7, 2:7] = True  # touching the blob: within the tolerance, not false
    assert not has_false_blob(blob, truth) and has_false_blob(blob, np.zeros((10, 10), bool))


def test_agents_use_the_perception_setting_and_the_oracle_keeps_ground_truth(tmp_path: Path) -> None:
    from objnav.agents.base import EpisodeInfo
    from objnav.agents.registry import make_agent
    from objnav.train.config import load_config
    from objnav.planning.evidence import EvidenceTracker
    from objnav.planning.targets import TargetTracker
    from objnav.types import Action

    weights = tmp_path / "seg.pt"
    torch.manual_seed(0)
    save_weights(weights, MobileNetV3LRASPP(SegmenterArch(width=0.5)).eval(), 5.0, TrainingRecord())
    cfg = load_config("cpu", overrides=["perception.kind=learned", f"perception.weights={weights}"])
    frontier = make_agent("frontier", cfg, 0)
    oracle = make_agent("oracle", cfg, 0)
    assert isinstance(frontier.segmenter, LearnedSegmenter) and isinstance(frontier.tracker, EvidenceTracker)
    assert isinstance(oracle.segmenter, GroundTruthSegmenter) and isinstance(oracle.tracker, TargetTracker)
    assert load_config("cpu").perception.kind == "learned"  # the profiles' default (issue 10)
    gt = make_agent("frontier", load_config("cpu", overrides=["perception.kind=gt"]), 0)
    assert isinstance(gt.segmenter, GroundTruthSegmenter) and isinstance(gt.tracker, TargetTracker)
    rng = np.random.default_rng(0)
    frontier.reset(EpisodeInfo())
    for step in range(3):  # scores flow through mapping, the tracker's misses and planning
        obs = random_frame(rng)
        obs.pose[:] = (0.25 * step, 0.0, 0.0)
        assert isinstance(frontier.act(obs), Action)
    bad = load_config("cpu", overrides=["perception.kind=learned", f"perception.weights={tmp_path / 'x.pt'}"])
    with pytest.raises(WeightsError, match="x.pt: segmenter weights file not found"):
        make_agent("frontier", bad, 0)


def test_the_learner_checks_weights_without_keeping_them(tmp_path: Path) -> None:
    from objnav.perception import factory
    from objnav.train.config import load_config

    bad = load_config("cpu", overrides=["perception.kind=learned", f"perception.weights={tmp_path / 'x.pt'}"])
    with pytest.raises(WeightsError, match="x.pt: segmenter weights file not found"):
        factory.check_segmenter(bad.perception)  # the same error as make_segmenter
    factory._load.cache_clear()
    factory.check_segmenter(load_config("cpu").perception)  # the committed weights load
    assert factory._load.cache_info().currsize == 0  # and are not kept in this process


def test_cli_reports_bad_weights_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from objnav.cli import app

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not torch")
    for path in (tmp_path / "none.pt", corrupt):
        result = CliRunner().invoke(app, ["perception", "report", "--weights", str(path), "--out", str(tmp_path / "r")])
        assert result.exit_code == 2
        message = result.output.strip()
        assert message.startswith("error:") and str(path) in message and "\n" not in message
    assert not (tmp_path / "r").exists()  # nothing written


REPO = Path(__file__).resolve().parents[1]
COMMITTED_WEIGHTS = REPO / "models" / "segmenter_cpu.pt"
REPORT_METRICS = REPO / "results" / "perception" / "metrics.json"
# A 24-frame sample of one val house against the report's 600 frames of all five: the
# pooled IoU may fall this much below the report's figure by sampling alone.
IOU_TOLERANCE = 0.1
SAMPLE_FRAMES = 24


def test_committed_weights_reach_the_reports_val_iou(tmp_path_factory) -> None:
    from objnav.train.config import load_config
    from objnav.perception.evaluation import evaluate
    from objnav.perception.metrics import read_metrics
    from objnav.perception.renders import render_split
    from objnav.task.dataset import VAL_SEED_BASE, SplitSpec, build_dataset

    report = read_metrics(REPORT_METRICS).evaluation
    root = tmp_path_factory.mktemp("perceptionds") / "objnav_v1"
    one_house = SplitSpec("val", (VAL_SEED_BASE,), 2)
    build_dataset(root, [one_house], progress=False)
    cfg = load_config("cpu")
    frames = render_split(root, one_house, cfg.sim, cfg.embodiment, cfg.perception.train, SAMPLE_FRAMES, seed=0, with_instance=True,
                          progress=False)
    seg = LearnedSegmenter.from_file(COMMITTED_WEIGHTS)
    intrinsics = CameraIntrinsics.from_hfov(cfg.sim.width, cfg.sim.height, cfg.sim.hfov_deg)
    metrics = evaluate(seg, frames, intrinsics, cfg.mapping.category_min_score)
    # Channels in the wrong order (or weights that do not load right) would give an IoU near 0.
    assert metrics.pooled_iou >= report.pooled_iou - IOU_TOLERANCE, (metrics.pooled_iou, report.pooled_iou)


def test_a_noisy_depth_sensor_changes_only_the_segmenters_input() -> None:
    from objnav.perception.evaluation import frame_observation
    from objnav.perception.renders import with_depth_noise
    from objnav.task.robot_config import DepthNoiseConfig

    rng = np.random.default_rng(3)
    n = 4
    depth = rng.uniform(0.5, 4.0, (n, H, W)).astype(np.float16)
    labels = rng.integers(0, NUM_GOALS + 1, (n, H, W)).astype(np.uint8)
    frames = FrameSet(rng.integers(0, 256, (n, H, W, 3), dtype=np.uint8), depth, labels, None,
                      np.zeros(n, np.int32), ("h",), 5.0)
    cfg = DepthNoiseConfig(enabled=True)
    noisy = with_depth_noise(frames, cfg, (0.0, 5.0), seed=0)
    assert noisy.depth is frames.depth and noisy.labels is frames.labels  # truth untouched
    assert np.array_equal(noisy.sensor_depth, with_depth_noise(frames, cfg, (0.0, 5.0), seed=0).sensor_depth)
    assert not np.array_equal(noisy.sensor_depth, with_depth_noise(frames, cfg, (0.0, 5.0), seed=1).sensor_depth)
    intrinsics = CameraIntrinsics.from_hfov(W, H, 79.0)
    seen = frame_observation(noisy, 2, intrinsics).depth
    assert np.array_equal(seen, noisy.sensor_depth[2]) and not np.allclose(seen, depth[2].astype(np.float32))
    assert np.array_equal(frame_observation(frames, 2, intrinsics).depth, depth[2].astype(np.float32))
    # The Redwood invalid border reads as no return; the error grows with distance (disparity noise).
    border = noisy.sensor_depth[:, 0, :]
    assert np.all(border == 5.0)
    inner = (slice(None), slice(H // 4, 3 * H // 4), slice(W // 4, 3 * W // 4))
    err = np.abs(noisy.sensor_depth[inner] - depth[inner].astype(np.float32))
    near, far = depth[inner] < 1.5, depth[inner] > 3.0
    assert err[far].mean() > err[near].mean() > 0
    assert np.array_equal(noisy.subset(np.array([1, 3])).sensor_depth, noisy.sensor_depth[[1, 3]])
