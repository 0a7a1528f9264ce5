"""Typed perception results: the committed report files read back as stored, the old dict
layouts kept by ``as_dict``, and a malformed stored field named by file and field."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.perception.evaluation import DISTANCE_BINS_M, FLOOR_FP_FRAMES, FLOOR_RECALL, CategoryStats
from objnav.perception.learned import LearnedSegmenter, WeightsError, load_weights, save_weights
from objnav.perception.metrics import MetricsFileError, ReportMetrics, read_metrics
from objnav.perception.network import MobileNetV3LRASPP, SegmenterArch
from objnav.perception.records import EpochRow, TrainingRecord
from objnav.perception.report import report_markdown
from objnav.sim.categories import CATEGORIES

REPO = Path(__file__).resolve().parents[1]
COMMITTED_REPORTS = [REPO / "results" / "perception", REPO / "results" / "robot" / "perception_locobot"]
COMMITTED_WEIGHTS = REPO / "models" / "segmenter_cpu.pt"
# The layout of metrics.json before the metrics were typed: evaluate()'s keys, then the report's.
METRICS_KEYS = ["pooled_iou", "frames", "min_score", "categories", "mean_iou", "all_pass", "weights", "dataset",
                "val_houses", "train_houses", "train_frames", "epochs", "resolution", "ms_per_frame", "trained_on",
                "host", "commit", "seed", "in_depth", "depth_noise"]


def _old_summary(st: CategoryStats, frames: int) -> dict[str, object]:
    """``CategoryStats.summary`` as it was before :class:`CategoryMetrics` (the reference it must equal)."""
    iou = st.tp / max(1, st.tp + st.fp + st.fn)
    precision = st.tp / max(1, st.tp + st.fp)
    recall = st.tp / max(1, st.tp + st.fn)
    near = st.near_detected / st.near_views if st.near_views else float("nan")
    fp_share = st.fp_frames / max(1, frames)
    return {
        "iou": iou, "precision": precision, "recall": recall,
        "recall_by_distance": [float(d / v) if v else None for d, v in zip(st.detected, st.views)],
        "views_by_distance": st.views.tolist(),
        "near_recall": near, "near_views": st.near_views,
        "fp_frame_share": fp_share,
        "fp_sources": st.fp_sources(),
        "passes": bool(st.near_views and near >= FLOOR_RECALL and fp_share <= FLOOR_FP_FRAMES),
    }


def test_category_summary_as_dict_is_the_old_dict() -> None:
    rng = np.random.default_rng(0)
    for k in range(20):
        views = rng.integers(0, 4, len(DISTANCE_BINS_M))
        st = CategoryStats(tp=int(rng.integers(0, 500)), fp=int(rng.integers(0, 500)), fn=int(rng.integers(0, 500)),
                           views=views, detected=np.minimum(views, rng.integers(0, 4, len(views))),
                           near_views=int(rng.integers(0, 3)), fp_frames=int(rng.integers(0, 4)),
                           fp_on=rng.integers(0, 3, len(CATEGORIES)) * (k % 2))
        st.near_detected = int(rng.integers(0, st.near_views + 1))
        got, old = st.summary(10).as_dict(), _old_summary(st, 10)
        assert list(got) == list(old) and json.dumps(got) == json.dumps(old)  # as JSON: NaN != NaN in Python


@pytest.mark.parametrize("folder", COMMITTED_REPORTS, ids=lambda p: p.name)
def test_committed_metrics_read_back_as_stored(folder: Path) -> None:
    path = folder / "metrics.json"
    metrics = read_metrics(path)
    plain = metrics.as_dict()
    assert list(plain) == METRICS_KEYS
    assert json.loads(json.dumps(plain)) == json.loads(path.read_text())  # as JSON: the sensor's border is a tuple
    assert json.dumps(plain, indent=1, sort_keys=True) + "\n" == path.read_text()  # what write_report writes
    assert metrics.evaluation.categories["chair"].passes == plain["categories"]["chair"]["passes"]


@pytest.mark.parametrize("folder", COMMITTED_REPORTS, ids=lambda p: p.name)
def test_the_committed_report_rebuilds_from_its_metrics(folder: Path) -> None:
    """The whole report.md, the false-positive cells' order too: metrics.json is written with
    sorted keys, and reading it puts ``fp_sources`` back most first."""
    committed = (folder / "report.md").read_text()
    command = committed.splitlines()[2].removeprefix("Regenerate: `").removesuffix("`")
    assert report_markdown(read_metrics(folder / "metrics.json"), command) == committed


def test_an_older_metrics_file_reads(tmp_path: Path) -> None:
    data = json.loads((COMMITTED_REPORTS[0] / "metrics.json").read_text())
    del data["depth_noise"]
    for c in data["categories"].values():
        del c["fp_sources"]
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(data))
    metrics = read_metrics(path)
    assert metrics.depth_noise is None and metrics.evaluation.categories["tv"].fp_sources == {}
    assert "Depth input: the true depth." in report_markdown(metrics, "objnav perception report")


@pytest.mark.parametrize("field,value", [
    ("categories.chair.iou", "high"), ("categories.tv.recall_by_distance", [0.5, "far"]),
    ("categories.bed", 3), ("categories", [1]), ("ms_per_frame.cpu_ms", None), ("ms_per_frame", 7.4),
    ("frames", 600.5), ("weights", None), ("in_depth", "yes"), ("depth_noise.dropout_border", [0.1]),
    ("depth_noise.multiplier", "one"), ("train_frames", "many"),
])
def test_a_malformed_metrics_field_names_file_and_field(tmp_path: Path, field: str, value: object) -> None:
    data = json.loads((COMMITTED_REPORTS[1] / "metrics.json").read_text())
    *parents, key = field.split(".")
    holder = data
    for part in parents:
        holder = holder[part]
    if value is None:
        del holder[key]
    else:
        holder[key] = value
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(data))
    with pytest.raises(MetricsFileError, match=f"^{re.escape(f'{path}: field {field!r} must be ')}") as err:
        read_metrics(path)
    assert err.value.file == str(path) and err.value.field == field


def test_an_unreadable_metrics_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(MetricsFileError, match="metrics file not found"):
        read_metrics(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(MetricsFileError, match=f"^{re.escape(str(bad))}: not a readable metrics JSON file"):
        read_metrics(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(MetricsFileError, match="must hold a JSON object"):
        ReportMetrics.from_dict([1, 2], bad)


def test_the_committed_weights_record_reads_back_as_stored() -> None:
    stored = load_weights(COMMITTED_WEIGHTS)["record"]
    record = LearnedSegmenter.from_file(COMMITTED_WEIGHTS).record
    assert record.as_dict() == stored and list(record.as_dict()) == list(stored)
    assert record.device is None and record.extra == {}  # written before the device setting
    assert record.history[-1] == EpochRow(**stored["history"][-1])
    assert len(record.houses) == 25 and record.dataset == "objnav_v2 (version 2)"


def test_a_record_keeps_a_users_own_fields(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = MobileNetV3LRASPP(SegmenterArch(width=0.5)).eval()
    record = TrainingRecord(dataset="mine", houses=("a", "b"), history=(EpochRow(1, 2.0, 1.5, 0.25),),
                            extra={"note": "by hand", "history_note": [1]})
    path = tmp_path / "seg.pt"
    save_weights(path, net, 5.0, record)
    stored = load_weights(path)["record"]
    assert stored == {"dataset": "mine", "houses": ["a", "b"],
                      "history": [{"epoch": 1, "train_loss": 2.0, "val_loss": 1.5, "val_goal_miou": 0.25}],
                      "note": "by hand", "history_note": [1]}
    assert LearnedSegmenter.from_file(path).record == record


@pytest.mark.parametrize("field,value", [
    ("record.frames", "many"), ("record.dataset", 3), ("record.class_weights", ["x"]), ("record.sim", [1]),
    ("record.history[0]", {"epoch": 1, "train_loss": 1, "val_loss": 1, "val_goal_miou": 1, "seconds": "1"}),
])
def test_a_malformed_record_field_names_file_and_field(tmp_path: Path, field: str, value: object) -> None:
    torch.manual_seed(0)
    path = tmp_path / "seg.pt"
    save_weights(path, MobileNetV3LRASPP(SegmenterArch(width=0.5)).eval(), 5.0, TrainingRecord(history=()))
    payload = torch.load(path, map_location="cpu", weights_only=True)
    key = field.split(".")[1].split("[")[0]
    payload["record"][key] = [value] if field.endswith("[0]") else value
    torch.save(payload, path)
    with pytest.raises(WeightsError, match=f"^{re.escape(f'{path}: field {field!r} must be ')}") as err:
        LearnedSegmenter.from_file(path)
    assert err.value.field == field


def test_a_malformed_partial_history_names_the_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import objnav.perception.training as training
    from objnav.perception.config import SegmenterTrainConfig
    from objnav.perception.renders import FrameSet

    n, h, w = 4, 48, 64
    rng = np.random.default_rng(0)
    frames = FrameSet(rng.integers(0, 255, (n, h, w, 3), dtype=np.uint8), np.full((n, h, w), 2.0, np.float16),
                      rng.integers(0, 7, (n, h, w)).astype(np.uint8), None, np.zeros(n, np.int32), ("s",), 5.0)
    tcfg = replace(SegmenterTrainConfig(), width=0.5, epochs=2, batch_size=4, crop_height=32, crop_width=48)

    def stop(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "write_curve", stop)
    with pytest.raises(KeyboardInterrupt):
        training.train_segmenter(frames, frames, tcfg, tmp_path / "seg.pt", seed=1, progress=False)
    partial = tmp_path / "seg.pt.partial.pt"
    state = torch.load(partial, map_location="cpu", weights_only=True)
    assert list(state["history"][0]) == ["epoch", "train_loss", "val_loss", "val_goal_miou", "seconds"]
    state["history"][0]["val_loss"] = "low"
    torch.save(state, partial)
    with pytest.raises(WeightsError, match=f"^{re.escape(str(partial))}: field 'history\\[0\\]' must be "):
        training.train_segmenter(frames, frames, tcfg, tmp_path / "seg.pt", seed=1, progress=False)
