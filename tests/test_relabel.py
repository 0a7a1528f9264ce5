"""The failure split at the step limit, and relabelling finished evaluations from their logs."""

from __future__ import annotations

import json
import shlex
import shutil
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from objnav.agents.base import Agent, EpisodeInfo
from objnav.eval.harness import EPISODES_FILE, evaluate
from objnav.eval.plan import EvalError
from objnav.eval.relabel import relabel
from objnav.eval.results import RUN_FILE, SUMMARY_FILE, record_line
from objnav.task.dataset import SplitSpec
from objnav.task.metrics import episode_outcome
from objnav.train.config import Config, load_config
from objnav.types import Action, Observations

TINY = SplitSpec("evaltiny", (900_101, 900_102), 4)  # test_eval's split: the dataset is built once
DATASET_SPLITS = [TINY]
MAX_STEPS = 12


class LastStepStop(Agent):
    """Turns on the spot and STOPs on its last step, as the modular agents do."""

    name = "last-step-stop"

    def reset(self, info: EpisodeInfo) -> None:
        self.steps = 0

    def act(self, obs: Observations) -> Action:
        self.steps += 1
        return Action.STOP if self.steps >= MAX_STEPS else Action.TURN_LEFT


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config("cpu", None, [f"task.max_episode_steps={MAX_STEPS}", "sim.width=160", "sim.height=120"])


@pytest.fixture(scope="module")
def fresh(root: Path, cfg: Config, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("laststop")
    evaluate("last-step-stop", cfg, TINY, out_dir=out, root=root, progress=False, episodes_per_scene=2,
             agent_factory=lambda cfg, seed: LastStepStop())
    return out


def lines(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / EPISODES_FILE).read_text().splitlines()]


def as_labelled_before(folder: Path, tmp_path: Path) -> Path:
    """A copy of ``folder`` as the evaluation wrote it before the step-limit rule."""
    old = tmp_path / "old"
    shutil.copytree(folder, old)
    records = [{**r, "outcome": episode_outcome(r["success"], r["stop_called"], r["dts"], r["target_seen"]).value}
               for r in lines(folder)]
    (old / EPISODES_FILE).write_bytes(b"".join(record_line(r) for r in records))
    summary = json.loads((old / "summary.json").read_text())
    summary["outcomes"] = {k: sum(r["outcome"] == k for r in records) / len(records) for k in summary["outcomes"]}
    (old / "summary.json").write_text(json.dumps(summary, indent=1))
    return old


def test_a_stop_on_the_last_step_is_the_limits(fresh: Path) -> None:
    records = lines(fresh)
    # Every episode ran its 12 steps and ended on STOP, far from the chairs and never seeing one
    # (it turns on the spot at the start): a timeout while exploring, not a wrong-place stop.
    assert all(r["steps"] == MAX_STEPS and r["stop_called"] and not r["success"] for r in records)
    assert [r["outcome"] for r in records] == [
        "seen_not_reached" if r["target_seen"] else "timeout_exploring" for r in records]
    assert all(r["dts"] > 1.0 for r in records)  # the old rule: a stop more than 1 m away
    summary = json.loads((fresh / "summary.json").read_text())
    assert summary["outcomes"]["false_positive_stop"] == 0.0


def test_relabel_rewrites_old_labels_as_a_fresh_evaluation_writes_them(fresh: Path, tmp_path: Path) -> None:
    old = as_labelled_before(fresh, tmp_path)
    assert {r["outcome"] for r in lines(old)} == {"false_positive_stop"}
    result = relabel(old, "objnav relabel old")
    assert (result.changed, result.episodes) == (4, 4)
    assert result.before["false_positive_stop"] == 1.0 and result.after["false_positive_stop"] == 0.0
    assert (old / EPISODES_FILE).read_bytes() == (fresh / EPISODES_FILE).read_bytes()
    new, want = json.loads((old / "summary.json").read_text()), json.loads((fresh / "summary.json").read_text())
    assert new.pop("relabelled")["command"] == "objnav relabel old"
    assert new == want
    assert "relabelled from the episode log by `objnav relabel old`" in (old / "summary.md").read_text()
    again = relabel(old, "objnav relabel old")  # idempotent: nothing left to change
    assert again.changed == 0


def test_relabel_refuses_a_log_its_summary_does_not_match(fresh: Path, tmp_path: Path) -> None:
    old = as_labelled_before(fresh, tmp_path)
    summary = json.loads((old / "summary.json").read_text())
    summary["spl"]["mean"] += 0.01
    (old / "summary.json").write_text(json.dumps(summary, indent=1))
    log = (old / EPISODES_FILE).read_bytes()
    with pytest.raises(EvalError, match="field 'spl' does not come out of episodes.jsonl"):
        relabel(old, "x")
    assert (old / EPISODES_FILE).read_bytes() == log  # nothing written
    (old / "run.json").write_text("{}")
    with pytest.raises(EvalError, match=r"run.json: no field 'config.task.max_episode_steps'"):
        relabel(old, "x")


def test_relabel_command(fresh: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from objnav.cli import app

    old = as_labelled_before(fresh, tmp_path)
    result = CliRunner().invoke(app, ["relabel", str(old)])
    assert result.exit_code == 0, result.output
    assert "4 of 4 outcomes changed; false_positive_stop 1.000 -> 0.000" in result.output
    missing = CliRunner().invoke(app, ["relabel", str(tmp_path / "nowhere")])
    assert missing.exit_code == 2 and "run.json" in missing.output
    # The relabelled table, written to a file a document includes (`objnav compare --out`).
    table = tmp_path / "table.md"
    args = ["compare", "--outcomes", str(old), "--label", "Stopper", "--out", str(table)]
    monkeypatch.setattr(sys, "argv", ["objnav", *args])  # what a shell gives the console script
    shown = CliRunner().invoke(app, args)
    assert shown.exit_code == 0, shown.output
    text = table.read_text()
    assert text.startswith(f"Written by `{shlex.join(['objnav', *args])}` from the evaluations it names")
    assert "| Stopper | 0.000 [0.000, 0.000] |" in text
    row = next(line for line in text.splitlines() if line.startswith("| Stopper"))
    false_positive, seen, timeout = (float(c) for c in row.strip("|").split("|")[4:7])
    assert false_positive == 0.0 and seen + timeout == pytest.approx(1.0, abs=1e-3)  # every episode ran out of steps


def test_resuming_an_old_log_relabels_it_first(root: Path, cfg: Config, fresh: Path, tmp_path: Path,
                                               caplog: pytest.LogCaptureFixture) -> None:
    old = as_labelled_before(fresh, tmp_path)
    lines_before = (old / EPISODES_FILE).read_text().splitlines()
    (old / EPISODES_FILE).write_text("\n".join(lines_before[:2]) + "\n")  # an old run stopped half-way
    (old / "summary.json").unlink()
    with caplog.at_level("WARNING", logger="objnav.eval"):
        summary = evaluate("last-step-stop", cfg, TINY, out_dir=old, root=root, progress=False, episodes_per_scene=2,
                           agent_factory=lambda cfg, seed: LastStepStop())
    assert "2 episodes' failure split re-derived" in caplog.text
    # The continued log and its summary follow one rule: as a fresh evaluation's.
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert sorted(strip(lines(old)), key=str) == sorted(strip(lines(fresh)), key=str)
    assert summary.outcomes == json.loads((fresh / "summary.json").read_text())["outcomes"]


def test_committed_results_follow_the_step_limit_rule() -> None:
    """Every committed evaluation's labels are the rule's, and its summary's shares are its log's."""
    from objnav.eval.relabel import outcome_of, step_limit

    repo = Path(__file__).resolve().parents[1]
    checked = 0
    for log in sorted((repo / "results").rglob(EPISODES_FILE)):
        records = lines(log.parent)
        if not records or "target_seen" not in records[0]:
            continue  # v1 logs from before the failure split
        limit = step_limit(log.parent)
        stale = [r["episode_id"] for r in records if r["outcome"] != outcome_of(r, limit)]
        assert not stale, f"{log}: {len(stale)} stale outcomes (first {stale[0]}); run objnav relabel {log.parent}"
        summary = log.parent / SUMMARY_FILE
        if not summary.exists():
            # An evaluation still under way (committed part-done so it resumes elsewhere)
            # has labels to check but no shares yet; it must say what it is resuming.
            assert (log.parent / RUN_FILE).exists(), f"{log}: neither {SUMMARY_FILE} nor {RUN_FILE}"
            continue
        shares = json.loads(summary.read_text())["outcomes"]
        for kind, share in shares.items():
            assert share == pytest.approx(sum(r["outcome"] == kind for r in records) / len(records)), log
        checked += 1
    assert checked >= 30  # the baselines, the robot rows, Tables I-III and the tuning runs
