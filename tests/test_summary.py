"""The typed summary.json (objnav.eval.summary): every committed summary reads and writes back
byte for byte, and a malformed one is refused naming its file and field."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from objnav.eval.plan import EvalError
from objnav.eval.results import format_stat, metric_stat, paired_difference, summarize_records, write_summary
from objnav.eval.summary import SUMMARY_METRICS, EvalSummary, GroupStats, MetricStat, load_summary

RESULTS = Path(__file__).resolve().parents[1] / "results"
COMMITTED = sorted(RESULTS.rglob("summary.json"))
# Generations of summary.json: before the failure split and the Ray backend (no outcomes,
# no backend), then both, then relabelled by `objnav relabel` (README, "Evaluation").
GENERATIONS = {"old": lambda d: "outcomes" not in d and "backend" not in d,
               "current": lambda d: "outcomes" in d and "backend" in d and "relabelled" not in d,
               "relabelled": lambda d: "relabelled" in d}


def committed_doc() -> tuple[Path, dict]:
    path = next(p for p in COMMITTED if GENERATIONS["current"](json.loads(p.read_text())))
    return path, json.loads(path.read_text())


@pytest.mark.skipif(not COMMITTED, reason="no committed results in this checkout")
def test_every_committed_summary_reads_and_writes_back_byte_for_byte() -> None:
    seen = dict.fromkeys(GENERATIONS, 0)
    for path in COMMITTED:
        text = path.read_text()
        doc = json.loads(text)
        summary = EvalSummary.from_dict(doc, path)
        assert summary.as_dict() == doc and list(summary.as_dict()) == list(doc), path  # values and key order
        assert json.dumps(summary.as_dict(), indent=1, allow_nan=False) + "\n" == text, path
        assert load_summary(path.parent) == summary
        for name, test in GENERATIONS.items():
            seen[name] += test(doc)
    assert all(seen.values()), seen  # each generation is among them
    assert sum(seen.values()) == len(COMMITTED)


@pytest.mark.skipif(not COMMITTED, reason="no committed results in this checkout")
def test_write_summary_rewrites_a_committed_folder_unchanged(tmp_path: Path) -> None:
    path = COMMITTED[0]
    write_summary(tmp_path, load_summary(path))
    assert (tmp_path / "summary.json").read_bytes() == path.read_bytes()
    assert (tmp_path / "summary.md").read_bytes() == (path.parent / "summary.md").read_bytes()


@pytest.mark.skipif(not COMMITTED, reason="no committed results in this checkout")
@pytest.mark.parametrize("change, field", [
    (lambda d: d["success"].update(ci95=[0.1]), "field 'success'"),
    (lambda d: d["spl"].update(mean="0.3"), "field 'spl'"),
    (lambda d: next(iter(d["per_house"].values())).pop("dts"),
     "field 'per_house[\"val/house_200000.glb\"].dts' missing"),
    (lambda d: next(iter(d["per_category"].values()))["success"].update(ci95=None),
     "field 'per_category[\"bed\"].success'"),
    (lambda d: d.update(episodes=-1), "field 'episodes' must be a count"),
    (lambda d: d.update(seed="0"), "field 'seed' must be int"),
    (lambda d: d.update(git_dirty="no"), "field 'git_dirty' must be bool"),
    (lambda d: d.update(outcomes=[0.5]), "field 'outcomes'"),
    (lambda d: d.pop("per_house"), "not an objnav summary (field 'per_house' missing)"),
    (lambda d: d.update(relabelled={"git_commit": "abc"}), "field 'relabelled'"),
    (lambda d: d.update(relabelled={"command": "x", "git_dirty": "no"}), "field 'relabelled.git_dirty' must be bool"),
    (lambda d: next(iter(d["per_house"].values())).update(episodes=True),
     "field 'per_house[\"val/house_200000.glb\"].episodes' must be a count"),
])
def test_a_malformed_field_is_named_with_its_file(tmp_path: Path, change, field: str) -> None:
    _, doc = committed_doc()
    doc = copy.deepcopy(doc)
    change(doc)
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(EvalError) as err:
        load_summary(path)
    assert str(err.value).startswith(f"{path}: ") and field in str(err.value)
    assert err.value.file == str(path) and err.value.field and f"'{err.value.field}'" in str(err.value)


def test_load_summary_names_a_missing_or_broken_file(tmp_path: Path) -> None:
    with pytest.raises(EvalError, match="summary not found"):
        load_summary(tmp_path)
    (tmp_path / "summary.json").write_text("{")
    with pytest.raises(EvalError, match="not valid JSON"):
        load_summary(tmp_path)
    (tmp_path / "summary.json").write_text("[]")
    with pytest.raises(EvalError, match="top level must be an object"):
        load_summary(tmp_path)


def records(success: list[int]) -> list[dict]:
    return [{"episode_id": f"e{k}", "scene_id": "val/h.glb", "category": "bed", "success": float(w), "spl": 0.5 * w,
             "softspl": 0.5, "dts": 0.0 if w else 2.0, "path_length": 4.0, "collisions": 0, "steps": 30,
             "start_distance": 2.0, "stop_called": True, "seconds": 1.0} for k, w in enumerate(success)]


def test_a_hand_made_summary_keeps_what_it_lacks_and_what_objnav_does_not_know() -> None:
    """A summary without provenance (hand-made, or from an early objnav) is written back without it,
    and an unknown key survives a rewrite (written last)."""
    stats = summarize_records(records([1, 0, 1]))
    doc = {"agent": "a", "split": "val", **stats.stats_dict(), "plan_digest": "d", "note": {"by": "hand"}}
    summary = EvalSummary.from_dict(doc, "x.json")
    assert summary.as_dict() == doc and list(summary.as_dict()) == list(doc)
    assert summary.extra == {"note": {"by": "hand"}} and "checkpoint" in summary.missing
    assert summary.profile is None and summary.outcomes is None  # records without outcomes: no failure split
    full = EvalSummary.from_stats(stats, agent="a", split="val")  # built in code: every provenance field written
    assert list(full.as_dict())[:3] == ["agent", "split", "profile"] and full.as_dict()["checkpoint"] is None
    assert "backend" not in full.as_dict() and "relabelled" not in full.as_dict()  # written only when set


def test_a_stat_is_its_mean_and_interval() -> None:
    one = metric_stat([0.5])  # under 2 episodes: no interval
    assert one == MetricStat(0.5, None, None) and one.as_dict() == {"mean": 0.5, "ci95": [None, None]}
    assert format_stat(one) == "0.500 [n/a]" and not one.has_interval
    same = metric_stat([1.0, 1.0, 1.0])
    assert format_stat(same) == "1.000 [1.000, 1.000]" and same.has_interval
    assert MetricStat.from_dict(same.as_dict(), "x") == same
    a = {("h", "e0"): {"success": 1.0}, ("h", "e1"): {"success": 0.0}}
    b = {("h", "e0"): {"success": 0.0}, ("h", "e1"): {"success": 0.0}}
    assert paired_difference(a, b, "success").mean == 0.5
    stats = summarize_records(records([1, 0]))
    assert [stats.stat(m) for m in SUMMARY_METRICS] == [getattr(stats, m) for m in SUMMARY_METRICS]
    group = stats.per_category["bed"]
    assert isinstance(group, GroupStats) and group.episodes == 2 and group.stat("success") == stats.success
    with pytest.raises(KeyError, match="no summary metric 'speed'"):
        stats.stat("speed")
