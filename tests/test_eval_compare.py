"""``compare``: tables of several evaluations side by side (means, the failure split, paired
differences, success per category), on evaluations of the tiny split and on hand-made folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from eval_helpers import MAX_STEPS, PER_SCENE, TINY, cfg, lines, run, turn_left, walker_run  # noqa: F401 (fixtures)
from objnav.train.config import Config
from objnav.eval.harness import EPISODES_FILE
from objnav.eval.results import compare_table
from objnav.task.dataset import content_file
from objnav.task.episodes import load_episodes

DATASET_SPLITS = [TINY]


def test_paired_episodes_for_every_agent(root: Path, cfg: Config, walker_run: Path, tmp_path: Path) -> None:
    np.random.seed(123)
    expected_draw = np.random.random()
    np.random.seed(123)
    left = run(root, cfg, tmp_path / "left", factory=turn_left, name="turn-left")
    assert np.random.random() == expected_draw  # an inline run leaves the caller's random stream alone
    a = [(r["scene_id"], r["episode_id"]) for r in lines(walker_run)]
    b = [(r["scene_id"], r["episode_id"]) for r in lines(tmp_path / "left")]
    # Independently: the first PER_SCENE episodes of each house file, houses by name.
    expected = []
    for seed in sorted(TINY.house_seeds):
        eps = load_episodes(content_file(root, TINY.name, TINY.house_name(seed)))
        expected += [(e.scene_id, e.episode_id) for e in eps[:PER_SCENE]]
    assert a == b == expected
    walker_summary = json.loads((walker_run / "summary.json").read_text())
    assert left.plan_digest == walker_summary["plan_digest"]
    assert all(r["path_length"] == 0.0 and r["steps"] == MAX_STEPS and not r["stop_called"]
               for r in lines(tmp_path / "left"))
    table = compare_table([walker_run, tmp_path / "left"], labels=["Walker", "Left"])
    assert table.splitlines()[0] == "| Method | Success | SPL | DTS (m) |"
    assert f"| Left | {left.success.mean:.3f} [" in table
    split = compare_table([walker_run, tmp_path / "left"], labels=["Walker", "Left"], outcomes=True).splitlines()
    assert split[0].endswith("| False-positive stop | Seen, not reached | Timeout exploring |")
    # An agent that never moves never calls STOP: its failures are timeouts, none a stop.
    fp, seen, timeout = (float(c) for c in split[3].strip("|").split("|")[4:7])
    assert fp == 0.0 and seen + timeout == pytest.approx(1.0 - left.success.mean, abs=1e-3)
    # Paired differences, walker minus left: the mean of the per-episode differences, by hand.
    diff = compare_table([walker_run, tmp_path / "left"], labels=["Walker", "Left"], differences=True).splitlines()
    by_id = {r["episode_id"]: r for r in lines(tmp_path / "left")}
    dts = np.mean([r["dts"] - by_id[r["episode_id"]]["dts"] for r in lines(walker_run)])
    assert diff[-1].startswith("| Left | ") and f"| {dts:.3f} [" in diff[-1]
    # Success per category: each cell is that category's episodes' mean, by hand.
    cats = compare_table([walker_run, tmp_path / "left"], labels=["Walker", "Left"], categories=True).splitlines()
    head = cats.index("| Category | Episodes | Walker | Left |")
    for row in cats[head + 2:]:
        name, n, walker, _ = (c.strip() for c in row.strip("|").split("|"))
        mine = [r["success"] for r in lines(walker_run) if r["category"] == name]
        assert int(n) == len(mine) and walker.startswith(f"{np.mean(mine):.3f}")
    assert len(cats) - head - 2 == len({r["category"] for r in lines(walker_run)})


# Two hand-made paired evaluations of 4 episodes (test_compare_differences_are_paired_per_episode).
PAIRED_IDS = ("e0", "e1", "e2", "e3")
PAIRED_SUCCESS = ((1, 1, 0, 0), (0, 1, 0, 0))  # first minus second, per episode: 1, 0, 0, 0
PAIRED_DTS = ((1.0, 2.0, 3.0, 4.0), (0.5, 1.5, 2.5, 3.5))  # every episode 0.5 m apart


def write_eval_folder(folder: Path, agent: str, success: tuple[int, ...], dts: tuple[float, ...],
                      reverse_log: bool = False) -> None:
    """An evaluation folder as the harness leaves it: episodes.jsonl, then the summary made from it."""
    from objnav.eval.results import EvalSummary, record_line, summarize_records, write_summary

    records = [{"episode_id": e, "scene_id": "val/h.glb", "category": "bed", "success": float(w), "spl": 0.5 * w,
                "softspl": 0.5 * w, "dts": d, "path_length": 4.0, "collisions": 0, "steps": 30,
                "start_distance": 2.0, "stop_called": True, "seconds": 1.0}
               for e, w, d in zip(PAIRED_IDS, success, dts)]
    folder.mkdir(parents=True)
    ordered = records[::-1] if reverse_log else records
    (folder / EPISODES_FILE).write_bytes(b"".join(record_line(r) for r in ordered))
    write_summary(folder, EvalSummary.from_stats(summarize_records(records), agent=agent, split="val",
                                                 plan_digest="same"))


def test_compare_differences_are_paired_per_episode(tmp_path: Path) -> None:
    """The paired interval of constant differences has no width; an unpaired one would be about +-1 m."""
    from objnav.cli import app

    for name, success, dts in zip("ab", PAIRED_SUCCESS, PAIRED_DTS):
        # b's log in reverse: the pairing must go by episode, not by line.
        write_eval_folder(tmp_path / name, name, success, dts, reverse_log=name == "b")
    res = CliRunner().invoke(app, ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--differences",
                                   "--label", "A", "--label", "B"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert lines[lines.index("| A minus | Success | SPL | DTS (m) |") + 1] == "|---|---|---|---|"
    row = [line for line in lines if line.startswith("| B | ")]
    assert len(row) == 2  # the B row of the means table, then its row of differences
    success, spl, dts = (c.strip() for c in row[1].strip("|").split("|")[1:])
    # DTS: every episode differs by exactly 0.5, so every resample's mean is 0.5.
    assert dts == "0.500 [0.500, 0.500]"
    # Success: differences 1, 0, 0, 0; resampled mean k/4, k ~ Bin(4, 1/4): P(k = 0) = 0.316 > 0.025,
    # P(k <= 2) = 0.949 < 0.975 < P(k <= 3) = 0.996, so the percentile bounds are 0 and 3/4.
    assert success == "0.250 [0.000, 0.750]"
    # SPL = success / 2: differences 0.5, 0, 0, 0, the same bounds halved.
    assert spl == "0.125 [0.000, 0.375]"
