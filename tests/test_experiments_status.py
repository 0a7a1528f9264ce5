"""``objnav experiment --status``: a row's state, its time left and the work left, from hand-made rows
(and hand-written evaluation folders where the choice of rows to time one by is the point)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from objnav.experiments import TABLES
from objnav.experiments.status import PartStatus, status_markdown, work_left
from train_helpers import VAL_SPLIT

DATASET_SPLITS = [VAL_SPLIT]  # the plan an evaluation's episodes are counted against
PLANNED = VAL_SPLIT.episodes_per_house  # its one house's 2 episodes
FRAMES = 80  # the runs' budget (--frames): an evaluation folder of 80 frames or more is of a trained run


def test_a_rows_state_follows_its_training_then_its_evaluation() -> None:
    split2 = TABLES["table2"].parts[1]

    def state(frames: int | None, episodes: int = 0, finished: bool = False, budget: int | None = 100,
              running: bool = False) -> str:
        return PartStatus(split2, None, frames, budget, None, episodes, 1000, finished, running).state

    assert state(None) == "not started"
    assert state(None, running=True) == "training"  # started, before its first checkpoint
    assert state(100, running=True) == "evaluating"  # its evaluation has begun, no episode yet
    assert state(40) == "training"
    assert state(100) == "evaluation not started"
    assert state(103, episodes=290) == "evaluating"
    assert state(103, episodes=1000, finished=True) == "done"
    assert state(None, episodes=5, budget=None) == "evaluating"  # a fixed agent has nothing to train


def test_a_training_rows_progress_counts_the_metrics_log_past_its_checkpoint() -> None:
    split2 = TABLES["table2"].parts[1]

    def row(frames: int | None, logged: int | None, running: bool = True, rate: float | None = 50.0) -> PartStatus:
        return PartStatus(split2, None, frames, 120000, None, 0, 1000, False, running, logged, rate)

    # 60000 frames left at 50 frames/s: 20 minutes.
    assert row(40000, 60000).logged_progress() == "60000 logged, about 20 min left at 50 frames/s"
    # The so-far banner (committed with the table) names the frames, not a time that goes stale.
    assert row(40000, 60000).describe() == "training, 40000 / 120000 frames; 60000 logged"
    assert row(40000, 60000, running=False).logged_progress() == "60000 logged"  # no rate for a stopped run
    assert row(None, 3000).logged_progress() == "3000 logged, about 39 min left at 50 frames/s"
    assert row(40000, 40000).logged_progress() == ""  # nothing past the checkpoint
    assert row(40000, None).describe() == "training, 40000 / 120000 frames"
    assert row(120000, 120500).logged_progress() == ""  # trained: its evaluation is what is left
    table = status_markdown([row(40000, 60000)])
    assert "| 40000 / 120000 (60000 logged, about 20 min left at 50 frames/s) | 0 / 1000 | training, running now |" in table
    # A trained run says the speed it trained at (its machine's, beside the one training now).
    assert "| 120100 / 120000 (at 50 frames/s) | 0 / 1000 | evaluation not started |" in status_markdown(
        [row(120100, 120100, running=False)])
    assert "| 120100 / 120000 | 0 / 1000 |" in status_markdown([row(120100, None, running=False, rate=None)])


def test_an_evaluating_rows_time_left_is_its_episodes_mean_over_the_workers() -> None:
    split2 = TABLES["table2"].parts[1]

    def row(episodes: int, running: bool = True, episode_s: float | None = 4.8) -> PartStatus:
        return PartStatus(split2, None, 120099, 120000, None, episodes, 1000, False, running, None, None, episode_s)

    # 400 episodes left at 4.8 s each, two at a time: 16 minutes.
    assert row(600).evaluation_left(2) == "about 16 min left with 2 workers"
    assert row(600).evaluation_left(1) == "about 32 min left with 1 worker"
    assert row(600, running=False).evaluation_left(2) == ""  # no process on it: no time
    assert row(0, episode_s=None).evaluation_left(2) == ""  # no episode yet to time
    assert "| 600 / 1000 (about 16 min left with 2 workers) | evaluating, running now |" in status_markdown([row(600)], 2)


def test_an_evaluations_time_left_goes_by_the_same_episodes_in_finished_evaluations() -> None:
    """The plan runs the houses in order and a later house's episodes take longer: the time
    left is those episodes' times in finished evaluations of the kind, at this row's pace."""
    from objnav.experiments.status import _seconds_left

    planned = {("h1", f"e{i}") for i in range(4)} | {("h2", f"e{i}") for i in range(4)}
    peer_a = {**{("h1", f"e{i}"): 2.0 for i in range(4)}, **{("h2", f"e{i}"): 10.0 for i in range(4)}}
    peer_b = {**{("h1", f"e{i}"): 4.0 for i in range(4)}, **{("h2", f"e{i}"): 14.0 for i in range(4)}}
    own = {("h1", f"e{i}"): 4.5 for i in range(4)}  # 1.5x the peers' mean (3 s) on the first house
    # The second house at 1.5 x its peers' mean (12 s): 4 x 18 s, where the mean so far says 4 x 4.5 s.
    assert _seconds_left(own, [peer_a, peer_b], planned) == pytest.approx(4 * 18.0)
    assert _seconds_left(own, [], planned) is None and _seconds_left(own, [peer_a], None) is None
    # An episode no finished evaluation has goes at this row's own mean.
    assert _seconds_left(own, [peer_a], planned | {("h3", "e0")}) == pytest.approx(4 * 10.0 * 2.25 + 4.5)
    split2 = TABLES["table2"].parts[1]
    row = PartStatus(split2, None, 120099, 120000, None, 600, 1000, False, True, None, None, 4.8, left_s=2400.0)
    assert row.evaluation_left(2) == "about 20 min left with 2 workers"  # 2400 s of one worker, two at a time
    assert work_left([row], workers=2)[0] == pytest.approx(1200.0)


def test_an_evaluations_time_left_goes_only_by_finished_evaluations_of_its_kind(root: Path, tmp_path: Path) -> None:
    """DrQ with ground-truth perception evaluates DrQ's own run, but its episodes cost otherwise
    (no segmenter): DrQ's finished times, at its pace, would say 3 s left where its own say 1 s."""
    from objnav.eval.plan import episode_key, select_episodes
    from objnav.eval.results import record_line
    from objnav.experiments.status import table_status
    from objnav.task.dataset import load_split

    out, runs = tmp_path / "paper", tmp_path / "runs"
    first, second = (episode_key(ep) for ep in select_episodes(load_split(root, VAL_SPLIT), PLANNED))

    def evaluation(folder: str, seconds: dict[tuple[str, str], float], finished: bool) -> None:
        """An evaluation folder of DrQ's run with these episodes' wall seconds (and its summary when finished)."""
        path = out / "evals" / folder
        path.mkdir(parents=True)
        records = [{"episode_id": episode, "scene_id": scene, "category": "bed", "success": False, "spl": 0.0,
                    "softspl": 0.0, "dts": 2.0, "path_length": 4.0, "collisions": 0, "steps": 40,
                    "start_distance": 2.0, "stop_called": False, "seconds": s}
                   for (scene, episode), s in seconds.items()]
        (path / "episodes.jsonl").write_bytes(b"".join(record_line(r) for r in records))
        (path / "run.json").write_text(json.dumps({"checkpoint": str(runs / "cpu" / "drq" / "last.pt")}))
        if finished:
            (path / "summary.json").write_text("{}")  # the status reads only that it is written

    evaluation(f"drq-{FRAMES}f", {first: 10.0, second: 30.0}, finished=True)
    evaluation(f"drq_gt-{FRAMES}f", {first: 1.0}, finished=False)
    rows = table_status("table1", "cpu", out, runs_dir=runs, parts=["drq", "drq_gt"], frames=FRAMES,
                        episodes_per_scene=PLANNED, root=root, eval_split=VAL_SPLIT)
    drq, gt = rows
    assert (drq.state, gt.state) == ("done", "evaluating") and drq.eval_kind != gt.eval_kind
    assert (gt.episodes, gt.planned, gt.episode_s) == (1, PLANNED, 1.0)
    assert gt.left_s is None  # no finished evaluation of its own kind to go by
    # Its second episode at its own mean so far, 1 s, one worker: 1 s. (DrQ's as its peer: pace 1 / 10, x 30 s = 3 s.)
    assert work_left(rows, 1) == (pytest.approx(1.0), [])


def test_the_work_left_times_each_row_at_its_own_rate_else_at_its_kinds() -> None:
    parts = {p.name: p for p in TABLES["seeds"].parts}
    budget = 120000

    def row(name: str, frames: int | None, *, logged: int | None = None, rate: float | None = None,
            episodes: int = 0, episode_s: float | None = None, finished: bool = False,
            running: bool = False) -> PartStatus:
        trained = parts[name].trained
        return PartStatus(parts[name], None, frames, budget if trained else None, None, episodes, 1000, finished,
                          running, logged, rate, episode_s)

    rows = [
        row("drq", 120100, rate=40.0, episodes=1000, episode_s=6.0, finished=True),  # done: counts nothing
        # 40000 frames left at its own 20 frames/s (2000 s), then 1000 episodes at drq's 6 s, 2 at a time (3000 s)
        row("drq_seed1", 60000, logged=80000, rate=20.0, running=True),
        # not started: at the rate of its kind running now (20, not the done run's 40): 6000 s + 3000 s
        row("drq_seed2", None),
        row("semexp_seed1", None),  # no SemExp row with a rate: not counted, and named
        row("frontier", None, episodes=400, episode_s=3.0),  # 600 episodes at 3 s, 2 at a time: 900 s
    ]
    seconds, untimed = work_left(rows, workers=2)
    assert seconds == pytest.approx(2000 + 3000 + 6000 + 3000 + 900)
    assert untimed == ["semexp_seed1"]
    assert work_left(rows, workers=1)[0] == pytest.approx(2000 + 6000 + 6000 + 6000 + 1800)
    text = status_markdown(rows, 2)
    assert "1 of 5 rows done." in text
    assert "Left: about 4.1 h of this machine" in text and "not counted, no rate of their kind or no count of its episodes yet: semexp_seed1" in text
    assert "Left:" not in status_markdown(rows[:1], 2)  # nothing left to time
    # A new machine whose val episodes are not built yet: nothing can be timed, and it says why
    # instead of "about 0.0 h".
    unbuilt = status_markdown([dataclasses.replace(r, planned=None) for r in rows], 2)
    assert "Left: not known yet" in unbuilt and "about 0.0 h" not in unbuilt
    assert "The val episodes are not built here" in unbuilt and "`objnav data build`" in unbuilt
    # Two rows of one run (Table I's DrQ and its ground-truth evaluation): its frames count once.
    run = Path("runs/experiments/cpu/drq_seed1")
    shared = [rows[0]] + [dataclasses.replace(rows[1], run_dir=run)] * 2
    assert work_left(shared, workers=2)[0] == pytest.approx(2000 + 3000 + 3000)


def test_first_untrained_takes_the_agents_in_order_then_the_tables_rows() -> None:
    from objnav.experiments.status import first_untrained

    parts = {p.name: p for p in TABLES["seeds"].parts}

    def row(name: str, frames: int | None) -> PartStatus:
        budget = None if not parts[name].trained else 240000
        return PartStatus(parts[name], None, frames, budget, None, 0, 1000, False)

    rows = [row("drq", 240159), row("drq_seed1", 240011), row("drq_seed2", 120000), row("drq_seed3", None),
            row("semexp", 240763), row("semexp_seed1", None), row("frontier", None)]
    assert first_untrained(rows, ("drq", "semexp")) == "drq_seed2"  # stopped half-way: resumes first
    assert first_untrained(rows, ("semexp", "drq")) == "semexp_seed1"
    done = [dataclasses.replace(r, frames=r.budget) for r in rows]
    assert first_untrained(done[:3] + rows[3:], ("drq", "semexp")) == "drq_seed3"
    assert first_untrained(done, ("drq", "semexp")) is None  # frontier has nothing to train
