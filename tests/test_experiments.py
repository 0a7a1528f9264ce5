"""``objnav experiment``: a table on a tiny budget, end to end, and its resume/lock rules."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from objnav.config import to_dict
from objnav.eval.results import EpisodeLog
from objnav.experiments import TABLES, ExperimentError, run_table
from objnav.eval.summary import SUMMARY_METRICS, EvalSummary, MetricStat
from objnav.experiments.report import (TableRow, _average, _bar_chart, _Run, _spread_lines, _trailing_mean,
                                       _training_lines)
from objnav.eval.harness import evaluate
from objnav.experiments.runner import (POLICY_FILE, finished_evaluation, part_config, run_folder, table_frames,
                                       trained_frames)
from objnav.experiments.status import status_markdown, table_status, write_so_far
from objnav.experiments.seeds import minus_fixed, seed_lines, seed_mean, seed_summary, welch_difference
from objnav.experiments.specs import GT_DRQ, METRICS, OURS, PLAIN_DRQ, SEEDS_PER_ROW, TABLE2_SPLITS, Budget
from objnav.train.config import load_config
from objnav.train.metrics_log import TrainingSummary
from train_helpers import TINY, TRAIN_SPLIT, VAL_SPLIT

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

FRAMES = 80  # one round of two 40-step episodes
# Student's t at 0.975 from printed tables: Welch's df of 98/19 = 5.16 lies between them.
T_975_DF5, T_975_DF6 = 2.5706, 2.4469


def without(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "seconds"}  # an episode's wall time differs between runs
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def made_up_summary(stats: dict[str, MetricStat]) -> EvalSummary:
    """A summary with these metrics (the others 0 without an interval) and no groups."""
    filled = {m: stats.get(m, MetricStat(0.0)) for m in SUMMARY_METRICS}
    return EvalSummary(episodes=1, **filled, per_category={}, per_house={}, episode_seconds=0.0, agent="made-up",
                       split="val")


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


def test_seed_statistics_against_hand_computed_intervals() -> None:
    m = seed_mean([0.5, 0.6, 0.7])  # sd 0.1; t(0.975, 2) = 4.3027 (tables): half-width 4.3027 x 0.1 / sqrt(3)
    assert (m.n, m.mean, m.sd) == (3, pytest.approx(0.6), pytest.approx(0.1))
    assert [m.ci_low, m.ci_high] == pytest.approx([0.6 - 0.248414, 0.6 + 0.248414], abs=1e-5)
    assert list(m.as_dict()) == ["n", "mean", "sd", "ci95"]  # the table JSON's layout
    # Equal spreads and sizes: Welch's df is 2 (n - 1) = 4, t(0.975, 4) = 2.7764; se = sqrt(2 x 0.01 / 3).
    w = welch_difference([0.5, 0.6, 0.7], [0.3, 0.4, 0.5])
    assert w.mean == pytest.approx(0.2) and w.df == pytest.approx(4.0)
    assert [w.ci_low, w.ci_high] == pytest.approx([0.2 - 0.226697, 0.2 + 0.226697], abs=1e-5)
    assert list(w.as_dict()) == ["mean", "ci95", "df"]
    f = minus_fixed([0.5, 0.6, 0.7], 0.55)
    assert f.mean == pytest.approx(0.05) and [f.ci_low, f.ci_high] == pytest.approx([0.05 - 0.248414, 0.05 + 0.248414],
                                                                                    abs=1e-5)
    assert seed_mean([0.4]).as_dict()["ci95"] == [None, None]
    assert welch_difference([0.4], [0.3, 0.5]).as_dict()["ci95"] == [None, None]


def test_welchs_interval_takes_each_groups_own_spread_and_the_welch_satterthwaite_df() -> None:
    """Unequal sizes and spreads, where Welch's interval and the pooled Student-t one differ:
    the pooled variance (0.07) and df 6 would give 0.1 +- 0.473 instead."""
    from scipy import stats as scipy_stats

    w = welch_difference([0.5, 0.6, 0.7], [0.1, 0.3, 0.5, 0.7, 0.9])
    assert w.mean == pytest.approx(0.1)  # 0.6 - 0.5
    # Variances of the means: 0.01 / 3 = 1/300 and (0.16 + 0.04 + 0 + 0.04 + 0.16) / 4 / 5 = 1/50; se^2 = 7/300.
    # df = (7/300)^2 / ((1/300)^2 / 2 + (1/50)^2 / 4) = (49/90000) / (19/180000) = 98/19.
    assert w.df == pytest.approx(98 / 19)
    t = float(scipy_stats.t.ppf(0.975, 98 / 19))  # the reference quantile, cross-checked against the tables
    assert T_975_DF6 < t < T_975_DF5 and t == pytest.approx(2.54709, abs=1e-5)
    half = t * (7 / 300) ** 0.5  # 2.54709 x 0.152753 = 0.389075
    assert [w.ci_low, w.ci_high] == pytest.approx([0.1 - half, 0.1 + half], abs=1e-9)
    assert [w.ci_low, w.ci_high] == pytest.approx([-0.289075, 0.489075], abs=1e-6)  # the hand values


def test_the_seeds_tables_summary_reads_each_rows_mean() -> None:
    spec = TABLES["seeds"]
    (ours_label, ours), (other_label, other) = spec.seed_groups
    means = {**{n: 0.5 + 0.01 * k for k, n in enumerate(ours)}, **{n: 0.45 for n in other}, "frontier": 0.55}
    rows = {n: made_up_summary({m: MetricStat(v) for m in ("success", "spl", "dts")}) for n, v in means.items()}
    summary = seed_summary(spec, rows)
    assert summary is not None
    assert summary.groups[ours_label]["success"].mean == pytest.approx(0.5 + 0.01 * (SEEDS_PER_ROW - 1) / 2)
    assert summary.groups[other_label]["success"].sd == pytest.approx(0.0)
    diff = summary.ours_minus[other_label]["success"]
    assert diff.mean == pytest.approx(0.05 + 0.01 * (SEEDS_PER_ROW - 1) / 2) and diff.ci_low > 0
    assert summary.minus_fixed[f"{ours_label} minus Nearest frontier"]["success"].mean == pytest.approx(
        0.5 + 0.01 * (SEEDS_PER_ROW - 1) / 2 - 0.55)
    assert list(summary.as_dict()) == ["values", "fixed", "groups", "ours_minus", "minus_fixed"]
    text = "\n".join(seed_lines(summary))
    assert f"| {ours_label} | {SEEDS_PER_ROW} | 0.540 [" in text and "Welch" in text
    assert seed_summary(TABLES["table1"], rows) is None and seed_lines(None) == []  # no seed groups: nothing


def test_the_seeds_table_is_written_with_its_summary_over_seeds(tmp_path: Path) -> None:
    from objnav.eval.results import record_line, summarize_records, write_summary
    from objnav.experiments.report import write_report
    from objnav.experiments.runner import PartResult

    spec = TABLES["seeds"]
    results = []
    for i, part in enumerate(spec.parts):
        folder = tmp_path / "evals" / part.name
        folder.mkdir(parents=True)
        wins = [True, i % 2 == 0, i % 3 == 0, False]  # a made-up pattern per row
        records = [{"episode_id": f"e{k}", "scene_id": "val/h.glb", "category": "bed", "success": w,
                    "spl": 0.5 * w, "softspl": 0.5, "dts": 0.0 if w else 2.0, "path_length": 4.0, "collisions": 0,
                    "steps": 30, "start_distance": 2.0, "stop_called": True, "seconds": 1.0}
                   for k, w in enumerate(wins)]
        (folder / "episodes.jsonl").write_bytes(b"".join(record_line(r) for r in records))
        write_summary(folder, EvalSummary.from_stats(summarize_records(records), agent=part.agent, split="val",
                                                     plan_digest="same"))
        results.append(PartResult(part, folder / "summary.json"))
    md = write_report(spec, results, tmp_path, profile="cpu", command="objnav experiment seeds",
                      episodes_per_scene=4, frames_per_run=FRAMES)
    text = md.read_text()
    assert md.name == "seeds.md" and "Over the seeds" in text and "Welch" in text
    assert "| SemExp | 0.579 | 0.280 | 2.050 |" in text  # the paper's Table I beside it
    # Ours (row 0) wins [T, T, T, F], seed 1 (row 1) [T, F, F, F]; ours minus it per episode: success 0, 1, 1, 0,
    # a resampled mean k/4, k ~ Bin(4, 1/2): P(k = 0) = 1/16 > 0.025, P(k <= 3) = 15/16 < 0.975: [0, 1].
    # SPL (0.5 a win): 0, 0.5, 0.5, 0 -> 0.25 [0, 0.5]; DTS (2 m a loss): 0, -2, -2, 0 -> -1 [-2, 0].
    differences = text.split("Paired differences")[1].split("Over the seeds")[0]
    assert ("| Our framework (DrQ), seed 1 | 0.500 [0.000, 1.000] | 0.250 [0.000, 0.500] | -1.000 [-2.000, 0.000] |"
            in differences.splitlines())
    doc = json.loads((tmp_path / "seeds.json").read_text())
    ours_label, ours = spec.seed_groups[0]
    expected = sum(next(r for r in doc["rows"] if r["part"] == n)["success"]["mean"] for n in ours) / len(ours)
    assert doc["seeds"]["groups"][ours_label]["success"]["mean"] == pytest.approx(expected)
    assert doc["seeds"]["values"][ours_label]["success"] == [
        next(r for r in doc["rows"] if r["part"] == n)["success"]["mean"] for n in ours]
    assert doc["seeds"]["fixed"] == {"Nearest frontier": {m: next(r for r in doc["rows"] if r["part"] == "frontier")[m]["mean"]
                                                          for m in ("success", "spl", "dts")}}
    assert "![seeds of each group](seeds_groups.png)" in text
    assert (tmp_path / "seeds_groups.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_training_table_times_a_run_by_its_running_seconds() -> None:
    """A run stopped for a while (paused_s) took its wall time less the pause: its minutes and
    frames/s from its wall time would halve its speed."""
    run = _Run("DrQ", [], TrainingSummary(800, 24, 960.0, (0.5, None, 0.3, 1.0), paused_s=480.0))
    lines = _training_lines({Path("r"): run})
    # 960 - 480 = 480 s running: 8.0 min, 800 / 480 = 1.67 frames/s; a quarter without a round is n/a.
    assert lines[-1] == "| DrQ | 800 | 24 | 8.0 | 1.7 | 0.50 / n/a / 0.30 / 1.00 |"
    assert lines[-3] == "| Row | Frames | Updates | Minutes | Frames/s | Train success by quarter |"
    assert _training_lines({Path("r"): _Run("Random", [], None)}) == []  # no metrics log: no training table


def test_the_training_success_curve_is_a_trailing_mean_from_the_first_round() -> None:
    """Each point averages itself and up to n - 1 rounds before it, so the curve starts at the first round."""
    # Windows by hand: [1], [1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 1], [1, 1, 1].
    assert _trailing_mean([1, 0, 0, 1, 1, 1], 3) == pytest.approx([1, 1 / 2, 1 / 3, 1 / 3, 2 / 3, 1])
    assert _trailing_mean([0.2, 0.4], 1) == pytest.approx([0.2, 0.4])  # a window of one is the values


def test_the_bar_charts_error_bars_are_the_intervals_offsets_from_the_mean(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """matplotlib's xerr is the length below and above each bar: the interval's bounds passed
    as they are would draw a whisker from 0.6 - 0.4 to 0.6 + 0.9."""
    from matplotlib.axes import Axes

    calls: list[tuple[list[int], list[float], list[list[float]]]] = []
    barh = Axes.barh
    monkeypatch.setattr(Axes, "barh", lambda ax, y, width, **kw: (calls.append((list(y), list(width), kw["xerr"])),
                                                                   barh(ax, y, width, **kw))[1])
    parts = {p.name: p for p in TABLES["table1"].parts}
    with_interval = MetricStat(0.6, 0.4, 0.9)
    without_interval = MetricStat(0.3, None, None)  # under 2 episodes: no bounds
    rows = [TableRow(parts["drq"], made_up_summary({m: with_interval for m, _ in METRICS}), {}),
            TableRow(parts["random"], made_up_summary({m: without_interval for m, _ in METRICS}), {})]
    _bar_chart(TABLES["table1"], rows, tmp_path / "bars.png", "Table I")
    assert len(calls) == len(METRICS)  # one panel a metric
    for y, width, (below, above) in calls:
        assert y == [0, 1] and width == pytest.approx([0.6, 0.3])
        assert below == pytest.approx([0.2, 0.0])  # 0.6 - 0.4; no interval: no bar below
        assert above == pytest.approx([0.3, 0.0])  # 0.9 - 0.6; no interval: none above
    assert (tmp_path / "bars.png").read_bytes()[:8] == PNG_MAGIC


def test_average_row_is_the_per_episode_mean_of_the_splits() -> None:
    keys = [("s", f"e{i}") for i in range(4)]
    # Table II's spread: split 1 lies half their per-episode difference above the mean.
    rows = [TableRow(TABLES["table2"].parts[i], made_up_summary(
                {m: MetricStat(v) for m, v in (("success", success), ("spl", success / 2), ("dts", 1 - success))}),
                {k: {"success": float(v), "spl": v / 2, "dts": 1.0 - v} for k, v in zip(keys, vals)})
            for i, (vals, success) in enumerate((([1, 0, 1, 1], 0.75), ([0, 0, 1, 1], 0.5)))]
    avg = _average(rows)
    assert avg["success"].mean == pytest.approx((3 / 4 + 2 / 4) / 2)
    assert avg["spl"].mean == pytest.approx(5 / 16)
    assert avg["dts"].mean == pytest.approx(1.0 - 5 / 8)
    lo, hi = avg["success"].ci_low, avg["success"].ci_high
    assert lo is not None and hi is not None and 0.0 <= lo <= avg["success"].mean <= hi <= 1.0
    # Per-episode success means 0.5, 0, 1, 1: a resample's mean is T/8, T the sum of 4 draws of 0, 1, 2 (in
    # halves; probabilities 1/4, 1/4, 1/2). P(T <= 1) = 5/256 = 0.020 < 0.025 < P(T <= 2) = 19/256 = 0.074:
    # 2.5% point 2/8; P(T = 8) = 1/16 > 0.025: 97.5% point 1. (0.020 is near 0.025: ~4 sd at 10000 resamples.)
    assert (lo, hi) == pytest.approx((0.25, 1.0), abs=1e-12)
    lines = _spread_lines(TABLES["table2"], rows)
    cells = {line.split(" | ")[0].strip("| "): line.split(" | ")[1] for line in lines if line.startswith("| Split ")}
    # Split 1 minus the mean, per episode: 0.5, 0, 0, 0; resampled mean 0.5 k/4, k ~ Bin(4, 1/4):
    # P(k = 0) = 0.316 > 0.025, P(k <= 2) = 0.949 < 0.975 < P(k <= 3) = 0.996, so bounds 0 and 0.375.
    assert cells["Split 1"] == "0.125 [0.000, 0.375]"
    assert cells["Split 2"] == "-0.125 [-0.375, 0.000]"  # -0.5, 0, 0, 0: the mirror image
    assert "Success 0.250 (0.500 to 0.750)" in lines[-1]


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
