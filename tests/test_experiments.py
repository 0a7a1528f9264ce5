"""``objnav experiment``: a table on a tiny budget, end to end, and its resume/lock rules;
the tables' specs (rows, seeds, budgets) and their bad-input errors.

The report's statistics and charts, from hand-made rows, are tested in test_experiments_report.py.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from experiment_helpers import FRAMES, PNG_MAGIC
from objnav.config import to_dict
from objnav.eval.results import EpisodeLog
from objnav.experiments import TABLES, ExperimentError, run_table
from objnav.eval.harness import evaluate
from objnav.experiments.runner import (POLICY_FILE, finished_evaluation, part_config, run_folder, table_frames,
                                       trained_frames)
from objnav.experiments.status import status_markdown, table_status, write_so_far
from objnav.experiments.specs import GT_DRQ, OURS, PLAIN_DRQ, SEEDS_PER_ROW, TABLE2_SPLITS, Budget
from objnav.train.config import load_config
from train_helpers import TINY, TRAIN_SPLIT, VAL_SPLIT

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")


def without(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "seconds"}  # an episode's wall time differs between runs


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
    assert f"Every trained row: {FRAMES} training frames" in text  # the budget in the table's header
    # The failure split: every row's outcome fractions add up to 1 (its one episode ends one way).
    split = text.split("How the episodes end")[1].split("Training (")[0]
    outcome_rows = [line for line in split.splitlines() if line.startswith("| ") and not line.startswith("| Row")]
    assert len(outcome_rows) == len(TABLES["table1"].parts)
    for line in outcome_rows:
        assert sum(float(c) for c in line.strip("| ").split(" | ")[1:]) == pytest.approx(1.0)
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
    assert (out / "training" / "drq" / "metrics.csv").is_file()  # the run's small files beside the table
    # One training row a run (the gt-perception row evaluates DrQ's run and adds none), its
    # totals those of the run's last metrics row.
    training = text.split("Training (")[1].split("The paper's numbers")[0]
    train_rows = [line.strip("| ").split(" | ") for line in training.splitlines()
                  if line.startswith("| ") and not line.startswith("| Row")]
    assert [r[0] for r in train_rows] == [p.label for p in TABLES["table1"].parts if p.name in ("semexp", "drq", "drq_plain")]
    assert [t["label"] for t in doc["training"]] == [r[0] for r in train_rows]
    with open(out / "training" / "drq" / "metrics.csv", newline="") as fh:
        last = list(csv.DictReader(fh))[-1]
    drq_row = next(r for r in train_rows if r[0] == rows_label(doc, "drq"))
    assert (int(drq_row[1]), int(drq_row[2])) == (int(last["frames"]), int(last["updates"]))
    # The perception row evaluates DrQ's own checkpoint, with ground truth; DrQ with the profile's.
    rows = {r["part"]: r for r in doc["rows"]}
    runs = {name: json.loads((Path(rows[name]["summary"]).parent / "run.json").read_text()) for name in ("drq", "drq_gt")}
    assert runs["drq"]["checkpoint"] == runs["drq_gt"]["checkpoint"]
    assert runs["drq_gt"]["config"]["perception"]["kind"] == "gt"
    assert runs["drq"]["config"]["perception"] == to_dict(load_config("cpu").perception)
    assert not (tmp_path / "runs" / "cpu" / "drq_gt").exists()  # no run of its own
    assert rows["drq_plain"]["frames"] >= FRAMES  # the plain setting is a run of its own


def rows_label(doc: dict, part: str) -> str:
    return next(r["label"] for r in doc["rows"] if r["part"] == part)


def test_table2_splits_differ_in_seed_and_houses_and_share_split1_with_table1() -> None:
    parts = TABLES["table2"].parts
    assert len(parts) == TABLE2_SPLITS and parts[0].name == TABLES["table1"].ours
    seeds = [dict(o.split("=") for o in p.overrides) for p in parts[1:]]
    assert [s["seed"] for s in seeds] == [s["train.houses_seed"] for s in seeds] == ["1", "2", "3", "4"]
    table3 = {p.label: p for p in TABLES["table3"].parts}
    assert table3["Random shift"].name == TABLES["table1"].ours
    assert table3["Flip"].overrides == ("drq.augmentation=flip",)


def test_the_seeds_table_trains_table1s_learned_rows_with_only_the_seed_changed() -> None:
    spec, table1 = TABLES["seeds"], {p.name: p for p in TABLES["table1"].parts}
    assert spec.budget is Budget.FULL and spec.paper_table == "table1"  # Table I's budget and comparison
    names = [p.name for p in spec.parts]
    assert len(names) == len(set(names)) == 2 * SEEDS_PER_ROW + 1
    for label, group in spec.seed_groups:
        base = table1[group[0]]  # seed 0 is Table I's own run, reused where it exists
        assert label == base.label and spec.parts[names.index(group[0])].overrides == base.overrides
        for k, name in enumerate(group[1:], start=1):
            part = spec.parts[names.index(name)]
            assert part.agent == base.agent and part.overrides == (*base.overrides, f"seed={k}")
    assert spec.fixed_rows == ("frontier",) and spec.parts[-1].reference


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
    result = CliRunner().invoke(app, ["experiment", "table2", "--status", "--so-far"])
    assert result.exit_code == 2 and "--status and --so-far: choose one" in result.output
    result = CliRunner().invoke(app, ["experiment", "table2", "--so-far", "--part", "drq"])
    assert result.exit_code == 2 and "drop --part" in result.output


def test_table1_rows_and_what_each_trains_and_evaluates_with() -> None:
    parts = {p.name: p for p in TABLES["table1"].parts}
    assert list(parts) == ["random", "semexp", "drq", "drq_plain", "drq_gt", "random-goal", "frontier"]
    plain = part_config("cpu", PLAIN_DRQ, [], None)
    assert not plain.drq.goal_map_channel and plain.drq.seed_decisions == 0
    ours = part_config("cpu", OURS, [], None)
    assert ours.drq.goal_map_channel and ours.drq.seed_decisions > 0
    semexp = load_config("cpu").semexp
    assert semexp.goal_map_channel  # the same input help as ours
    # Perception: the profile's (or the caller's) in training and evaluation; only the
    # perception row evaluates with ground truth, from the run of ours.
    learned = ["perception.kind=learned"]
    assert TABLES["table1"].trainer(GT_DRQ) is OURS
    assert part_config("cpu", OURS, learned, None).perception.kind == "learned"
    assert part_config("cpu", OURS, learned, None, evaluation=True).perception.kind == "learned"
    assert part_config("cpu", GT_DRQ, learned, None, evaluation=True).perception.kind == "gt"


def test_tables2_and_3_train_one_smaller_budget_in_runs_of_their_own() -> None:
    cpu = load_config("cpu")
    ablation = cpu.experiment.ablation_frames
    assert ablation is not None and ablation < cpu.train.total_frames  # nine runs at the full budget do not fit
    assert TABLES["table1"].budget is Budget.FULL and table_frames(TABLES["table1"], "cpu", [], None) is None
    for name in ("table2", "table3"):
        spec = TABLES[name]
        assert spec.budget is Budget.ABLATION and table_frames(spec, "cpu", [], None) == ablation
        assert run_folder(spec, spec.parts[0], ablation, own_budget=True).endswith(f"-{ablation}f")
    assert run_folder(TABLES["table1"], OURS, None, own_budget=False) == "drq"
    assert table_frames(TABLES["table2"], "cpu", [], 500) == 500  # --frames sizes every run
    assert table_frames(TABLES["table2"], "paper", [], None) is None  # the paper: 1M frames everywhere


def test_ablation_run_trains_its_own_budget_beside_table1s(root: Path, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "paper"
    extra = kwargs(root, tmp_path, frames=None)
    extra["overrides"] = extra["overrides"] + ["train.total_frames=40", f"experiment.ablation_frames={FRAMES}"]
    assert run_table("table3", "cpu", out, parts=["drq"], **extra) is None
    assert trained_frames(tmp_path / "runs" / "cpu" / f"drq-{FRAMES}f") >= FRAMES
    assert not (tmp_path / "runs" / "cpu" / "drq").exists()  # Table I's run is another
    assert (out / "training" / f"drq-{FRAMES}f" / "metrics.csv").is_file()  # its small files as soon as it ended
    assert list((out / "evals").iterdir())[0].name.startswith("drq-")
    # --status reads the same folders: the shared row done, the augmentations not started.
    status = {r.part.name: r for r in table_status("table3", "cpu", out, runs_dir=tmp_path / "runs",
                                                     episodes_per_scene=1, overrides=extra["overrides"], root=root,
                                                     eval_split=VAL_SPLIT)}
    shared = status["drq"]
    assert shared.state == "done" and shared.budget == FRAMES and shared.frames >= FRAMES
    assert shared.episodes == shared.planned == 1 and shared.eval_dir.name == f"drq-{shared.frames}f"
    assert [status[p].state for p in ("drq_flip", "drq_grayscale", "drq_rotate")] == ["not started"] * 3
    # --so-far: the table of the one row that is done, the other three named as still to come.
    from matplotlib.figure import Figure

    titles: list[str] = []
    suptitle = Figure.suptitle
    monkeypatch.setattr(Figure, "suptitle", lambda fig, t, **kw: (titles.append(t), suptitle(fig, t, **kw))[1])
    md = write_so_far("table3", "cpu", out, runs_dir=tmp_path / "runs", episodes_per_scene=1,
                      overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT, command="objnav experiment so-far")
    text = md.read_text()
    assert "(1 of 4 rows so far)" in text and "**In progress: 1 of 4 rows.**" in text
    assert titles == ["Table III: image augmentations (1 of 4 rows so far) (95% CI)",  # the charts say so too
                      "Table III: image augmentations (1 of 4 rows so far): learning curves"]
    assert "Flip (not started); Grayscale (not started); Rotate (not started)" in text
    table_rows = [line for line in text.split("How the episodes end")[0].splitlines() if line.startswith("| **Random shift** |")]
    assert len(table_rows) == 1 and "Paired differences" not in text  # nothing to pair with yet
    doc = json.loads((out / "table3.json").read_text())
    assert doc["complete"] is False and [r["part"] for r in doc["rows"]] == ["drq"]
    assert [p["label"] for p in doc["pending"]] == ["Flip", "Grayscale", "Rotate"]
    assert doc["rows"][0]["success"] == json.loads((shared.eval_dir / "summary.json").read_text())["success"]
    # The checkpoints gone (a fresh clone, another machine): the row is done from the results
    # alone, nothing retrains, and the table reads the same (its training from the copy).
    shutil.move(tmp_path / "runs", tmp_path / "runs_elsewhere")
    other = out / "evals" / "drq-99999f"  # Table I's run, say: another run folder, not this row's
    other.mkdir()
    (other / "summary.json").write_text((shared.eval_dir / "summary.json").read_text())
    (other / "run.json").write_text(json.dumps({"checkpoint": str(tmp_path / "x" / "cpu" / "drq" / "last.pt")}))
    assert finished_evaluation(out, shared.part, shared.run_dir, FRAMES) == shared.frames
    gone = table_status("table3", "cpu", out, runs_dir=tmp_path / "runs", parts=["drq"], episodes_per_scene=1,
                        overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT)
    assert [(r.part.name, r.state, r.frames) for r in gone] == [("drq", "done", shared.frames)]
    notices: list[str] = []
    assert run_table("table3", "cpu", out, parts=["drq"], **{**extra, "notice": notices.append}) is None
    assert any("nothing to train" in n for n in notices) and not (tmp_path / "runs").exists()
    again_md = write_so_far("table3", "cpu", out, runs_dir=tmp_path / "runs", episodes_per_scene=1,
                            overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT,
                            command="objnav experiment so-far")
    assert again_md.read_text() == text
    shutil.rmtree(other)
    shutil.move(tmp_path / "runs_elsewhere", tmp_path / "runs")
    (shared.eval_dir / "summary.json").unlink()  # as an evaluation stopped before its summary
    again = table_status("table3", "cpu", out, runs_dir=tmp_path / "runs", parts=["drq"], episodes_per_scene=1,
                         overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT)
    assert [(r.part.name, r.state) for r in again] == [("drq", "evaluating")]
    assert "0 of 1 rows done." in status_markdown(again)
    # The evaluation unfinished on a machine without the run's last.pt (a new one): it goes on
    # from the acting weights kept beside the results, trains nothing, and those act as
    # last.pt does (the same records as an evaluation of last.pt itself).
    policy = out / "training" / f"drq-{FRAMES}f" / POLICY_FILE
    assert json.loads((shared.eval_dir / "run.json").read_text())["checkpoint"] == str(policy.resolve())
    last = tmp_path / "runs_elsewhere" / "cpu" / f"drq-{FRAMES}f" / "last.pt"
    shutil.move(tmp_path / "runs", last.parents[1].parent)
    (shared.eval_dir / "episodes.jsonl").unlink()
    moved = table_status("table3", "cpu", out, runs_dir=tmp_path / "runs", parts=["drq"], episodes_per_scene=1,
                         overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT)
    assert [(r.part.name, r.state, r.frames) for r in moved] == [("drq", "evaluation not started", shared.frames)]
    notices = []
    assert run_table("table3", "cpu", out, parts=["drq"], **{**extra, "notice": notices.append}) is None
    assert any(f"its acting weights are in {policy.parent}" in n for n in notices), notices
    assert not (tmp_path / "runs").exists()
    cfg = part_config("cpu", shared.part, extra["overrides"], FRAMES, evaluation=True)
    evaluate("drq", cfg, VAL_SPLIT, 1, 1, tmp_path / "from_last", root=root, checkpoint=last, progress=False)
    from_policy, from_last = (EpisodeLog(d / "episodes.jsonl").read() for d in (shared.eval_dir, tmp_path / "from_last"))
    assert [without(r) for r in from_policy] == [without(r) for r in from_last] and len(from_last) == 1
    with pytest.raises(ExperimentError, match="table2: no row is done yet"):
        write_so_far("table2", "cpu", tmp_path / "empty", runs_dir=tmp_path / "runs", episodes_per_scene=1,
                     overrides=extra["overrides"], root=root, eval_split=VAL_SPLIT)
    with pytest.raises(ExperimentError, match="no part drq_shear"):
        table_status("table3", "cpu", out, parts=["drq_shear"], root=root)
