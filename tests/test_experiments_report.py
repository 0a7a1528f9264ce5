"""The experiment report's numbers from hand-made rows: statistics over seeds (means, Welch's
interval), the seeds table, the training table and curve, the bar chart's error bars and
Table II's average row with its spread."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiment_helpers import FRAMES, PNG_MAGIC
from objnav.experiments import TABLES
from objnav.eval.summary import SUMMARY_METRICS, EvalSummary, MetricStat
from objnav.experiments.report import (TableRow, _average, _bar_chart, _Run, _spread_lines, _trailing_mean,
                                       _training_lines)
from objnav.experiments.seeds import minus_fixed, seed_lines, seed_mean, seed_summary, welch_difference
from objnav.experiments.specs import METRICS, SEEDS_PER_ROW
from objnav.train.metrics_log import TrainingSummary

pytestmark = pytest.mark.usefixtures("one_thread")

# Student's t at 0.975 from printed tables: Welch's df of 98/19 = 5.16 lies between them.
T_975_DF5, T_975_DF6 = 2.5706, 2.4469


def made_up_summary(stats: dict[str, MetricStat]) -> EvalSummary:
    """A summary with these metrics (the others 0 without an interval) and no groups."""
    filled = {m: stats.get(m, MetricStat(0.0)) for m in SUMMARY_METRICS}
    return EvalSummary(episodes=1, **filled, per_category={}, per_house={}, episode_seconds=0.0, agent="made-up",
                       split="val")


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
