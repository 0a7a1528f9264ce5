"""``objnav experiment``: a table on a tiny budget, end to end, and its resume/lock rules."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from objnav.eval.results import EpisodeLog
from objnav.experiments import TABLES, ExperimentError, run_table
from objnav.experiments.report import _average
from objnav.experiments.runner import trained_frames
from objnav.experiments.specs import TABLE2_SPLITS
from train_helpers import TINY, TRAIN_SPLIT, VAL_SPLIT

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

FRAMES = 80  # one round of two 40-step episodes
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def kwargs(root: Path, tmp: Path, **extra) -> dict:
    base = dict(runs_dir=tmp / "runs", frames=FRAMES, episodes_per_scene=1, workers=1,
                overrides=TINY + ["train.eval_every_frames=0", "drq.seed_decisions=2"], root=root,
                train_split=TRAIN_SPLIT, eval_split=VAL_SPLIT, progress=False, command="objnav experiment test",
                notice=lambda s: None)
    base.update(extra)
    return base


def test_table1_on_a_tiny_budget_trains_evaluates_and_writes_its_table(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "paper"
    # One part first (as a parallel process would): no table yet.
    assert run_table("table1", "cpu", out, parts=["semexp"], **kwargs(root, tmp_path)) is None
    assert trained_frames(tmp_path / "runs" / "cpu" / "semexp") >= FRAMES
    assert not (out / "table1.md").exists()
    notices: list[str] = []
    md = run_table("table1", "cpu", out, **kwargs(root, tmp_path, notice=notices.append))
    assert md == out / "table1.md"
    assert any(n.startswith("semexp: trained") for n in notices)  # not trained a second time
    text = md.read_text()
    for label in ("Random", "SemExp (PPO)", "Our framework (DrQ)", "Nearest frontier", "Paired differences",
                  "The paper's numbers", "objnav experiment test"):
        assert label in text
    for png in ("table1_bars.png", "table1_curves.png"):
        assert (out / png).read_bytes()[:8] == PNG_MAGIC
    doc = json.loads((out / "table1.json").read_text())
    assert [r["part"] for r in doc["rows"]] == [p.name for p in TABLES["table1"].parts]
    # Every row was evaluated on the same episodes, and the table's numbers are theirs.
    for row in doc["rows"]:
        records = EpisodeLog(Path(row["summary"]).parent / "episodes.jsonl").read()
        assert len(records) == 1  # one val house, one episode of it
        assert row["success"]["mean"] == pytest.approx(sum(r["success"] for r in records) / len(records))
    random_row = doc["rows"][0]
    assert random_row["frames"] is None and random_row["success"]["mean"] == 0.0  # 40 random steps never succeed
    assert (out / "runs" / "drq" / "metrics.csv").is_file()  # the run's small files beside the table


def test_table2_splits_differ_in_seed_and_houses_and_share_split1_with_table1() -> None:
    parts = TABLES["table2"].parts
    assert len(parts) == TABLE2_SPLITS and parts[0].name == TABLES["table1"].ours
    seeds = [dict(o.split("=") for o in p.overrides) for p in parts[1:]]
    assert [s["seed"] for s in seeds] == [s["train.houses_seed"] for s in seeds] == ["1", "2", "3", "4"]
    table3 = {p.label: p for p in TABLES["table3"].parts}
    assert table3["Random shift"].name == TABLES["table1"].ours
    assert table3["Flip"].overrides == ("drq.augmentation=flip",)


def test_average_row_is_the_per_episode_mean_of_the_splits() -> None:
    keys = [("s", f"e{i}") for i in range(4)]
    rows = [{"records": {k: {"success": float(v), "spl": v / 2, "dts": 1.0 - v} for k, v in zip(keys, vals)}}
            for vals in ([1, 0, 1, 1], [0, 0, 1, 1])]
    avg = _average(rows)
    assert avg["success"]["mean"] == pytest.approx((3 / 4 + 2 / 4) / 2)
    assert avg["spl"]["mean"] == pytest.approx(5 / 16)
    assert avg["dts"]["mean"] == pytest.approx(1.0 - 5 / 8)
    lo, hi = avg["success"]["ci95"]
    assert 0.0 <= lo <= avg["success"]["mean"] <= hi <= 1.0


def test_bad_input_is_refused_with_a_clear_error(root: Path, tmp_path: Path) -> None:
    with pytest.raises(ExperimentError, match="unknown table 'table9'"):
        run_table("table9", "cpu", tmp_path / "o", **kwargs(root, tmp_path))
    with pytest.raises(ExperimentError, match="has no part nope"):
        run_table("table1", "cpu", tmp_path / "o", parts=["nope"], **kwargs(root, tmp_path))
    run_table("table1", "cpu", tmp_path / "o", parts=["random"], **kwargs(root, tmp_path))
    with pytest.raises(ExperimentError, match="holds results of another setting"):
        run_table("table1", "cpu", tmp_path / "o", parts=["random"], **kwargs(root, tmp_path, frames=FRAMES + 1))


def test_cli_names_a_bad_table_and_part() -> None:
    from typer.testing import CliRunner

    from objnav.cli import app

    result = CliRunner().invoke(app, ["experiment", "table9"])
    assert result.exit_code != 0 and "unknown table 'table9'" in result.output
    result = CliRunner().invoke(app, ["experiment", "table1", "--part", "nope"])
    assert result.exit_code != 0 and "table1 has no part nope" in result.output
