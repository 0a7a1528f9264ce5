"""Evaluation harness on a tiny generated split: summaries, resume, workers, videos, errors.

The ``compare`` tables made from its folders are tested in test_eval_compare.py.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import torch

from objnav.task.metrics import Outcome, summarize
import pytest
from PIL import Image
from typer.testing import CliRunner

from eval_helpers import MAX_STEPS, PER_SCENE, TINY, cfg, lines, run, turn_left, walker, walker_run  # noqa: F401 (fixtures)
from objnav.train.config import Config, load_config
from objnav.eval.harness import EPISODES_FILE, RUN_FILE, evaluate
from objnav.eval.local_pool import spawned_records
from objnav.eval.plan import EvalError, episode_key, select_episodes, share_bounds, split_for_workers, take_next
from objnav.eval.rollout import WorkerJob
from objnav.eval.results import OPTIONAL_RECORD_FIELDS, RECORD_FIELDS, EpisodeLog, record_key
from objnav.eval.video_maps import AGENT_RGB
from objnav.task.episodes import episodes_by_scene

DATASET_SPLITS = [TINY]
VOLATILE = ("seconds",)  # per-episode wall time differs between runs; everything else must not


def stable(records: list[dict]) -> dict:
    return {(r["scene_id"], r["episode_id"]): {k: v for k, v in r.items() if k not in VOLATILE} for r in records}


def test_summary_is_the_mean_of_the_log(walker_run: Path) -> None:
    summary = json.loads((walker_run / "summary.json").read_text())
    rows = lines(walker_run)
    assert len(rows) == summary["episodes"] == 2 * PER_SCENE
    assert all(list(r) == list(RECORD_FIELDS + OPTIONAL_RECORD_FIELDS) for r in rows)
    outcomes = summary["outcomes"]  # the failure split: shares of every outcome, summing to 1
    assert sum(outcomes.values()) == pytest.approx(1.0)
    assert set(outcomes) == {o.value for o in Outcome}
    for o in Outcome:  # each share, by hand: the fraction of the log's lines that ended this way
        assert outcomes[o.value] == pytest.approx(np.mean([r["outcome"] == o.value for r in rows]), abs=1e-12)
    assert outcomes["success"] == pytest.approx(summary["success"]["mean"])
    for key in ("success", "spl", "softspl", "dts", "path_length", "collisions", "steps"):
        values = np.array([float(r[key]) for r in rows])
        ref = summarize(values)  # the interval itself is tested in test_metrics
        assert summary[key]["mean"] == pytest.approx(values.mean(), abs=1e-12)
        assert summary[key]["ci95"] == pytest.approx([ref.ci_low, ref.ci_high], abs=1e-12)
        assert values.min() <= summary[key]["ci95"][0] <= summary[key]["ci95"][1] <= values.max()
    for house in {r["scene_id"] for r in rows}:
        dts = [r["dts"] for r in rows if r["scene_id"] == house]
        assert summary["per_house"][house]["episodes"] == len(dts)
        assert summary["per_house"][house]["dts"]["mean"] == pytest.approx(np.mean(dts), abs=1e-12)
    for cat, group in summary["per_category"].items():
        succ = [r["success"] for r in rows if r["category"] == cat]
        assert group["success"]["mean"] == pytest.approx(np.mean(succ), abs=1e-12)
    # A path never exceeds 0.25 m per step; turning-only episodes travel nothing.
    assert all(r["path_length"] <= 0.25 * r["steps"] + 1e-9 for r in rows)
    assert all(r["steps"] <= MAX_STEPS for r in rows)
    md = (walker_run / "summary.md").read_text()
    assert f"| DTS (m, geodesic) | {summary['dts']['mean']:.3f} [" in md
    assert summary["agent"] == "walker" and summary["split"] == TINY.name and summary["profile"] == "cpu"
    assert summary["machine"]["cpus"] >= 1 and "command" in summary and "git_commit" in summary
    assert summary["machine"]["cpus"] == os.cpu_count()  # this process's core count
    assert summary["machine"]["torch"] == torch.__version__  # the torch this process imported
    repo = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True)
    except OSError:  # no git on this machine
        head = None
    if head is None or head.returncode != 0:
        pytest.skip(f"{repo} is not a git checkout: git_commit has no HEAD to compare with")
    assert summary["git_commit"] == head.stdout.strip()  # HEAD of the checkout the package runs from
    # Dirty: tracked files under src/objnav changed since HEAD (untracked files and tests/ do not count).
    status = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no", "--",
                             "src/objnav"], capture_output=True, text=True, check=True)
    assert summary["git_dirty"] is bool(status.stdout.strip())


def test_resume_after_losing_half_the_log(root: Path, cfg: Config, walker_run: Path, tmp_path: Path,
                                         caplog: pytest.LogCaptureFixture) -> None:
    out = tmp_path / "resumed"
    out.mkdir()
    shutil.copy(walker_run / RUN_FILE, out / RUN_FILE)
    full = (walker_run / EPISODES_FILE).read_text().splitlines(keepends=True)
    half = len(full) // 2
    # Half the lines, then the first bytes of the next one (an interrupted write).
    (out / EPISODES_FILE).write_text("".join(full[:half]) + full[half][:25])
    with caplog.at_level(logging.WARNING, logger="objnav.eval"):
        resumed = run(root, cfg, out)
    assert any("truncated last line" in m for m in caplog.messages)
    assert len(lines(out)) == len(full)  # nothing counted twice, the fragment is gone
    assert stable(lines(out)) == stable(lines(walker_run))
    original = json.loads((walker_run / "summary.json").read_text())
    for key in ("episodes", "success", "spl", "softspl", "dts", "per_category", "per_house", "plan_digest"):
        assert resumed.as_dict()[key] == original[key]


def test_a_finished_folder_keeps_the_summary_that_made_it(root: Path, cfg: Config, walker_run: Path,
                                                           tmp_path: Path) -> None:
    """Running a finished evaluation again (a table collecting its rows) runs nothing and
    leaves summary.json as the run that made it wrote it: its command, commit and seconds."""
    out = tmp_path / "again"
    shutil.copytree(walker_run, out)
    before = {name: (out / name).read_bytes() for name in ("summary.json", "summary.md")}
    again = run(root, cfg, out, command="objnav experiment table1 (collecting rows)")
    assert {name: (out / name).read_bytes() for name in before} == before
    assert again.as_dict() == json.loads(before["summary.json"])
    # One more episode per house is new work: the summary is rewritten, with this call's command.
    more = run(root, cfg, out, episodes_per_scene=PER_SCENE + 1, command="objnav eval (more episodes)")
    assert more.episodes == 2 * (PER_SCENE + 1) and more.command == "objnav eval (more episodes)"
    assert json.loads((out / "summary.json").read_text())["command"] == "objnav eval (more episodes)"


def test_two_workers_match_one(root: Path, cfg: Config, walker_run: Path, tmp_path: Path) -> None:
    two = run(root, cfg, tmp_path / "two", workers=2)
    assert stable(lines(tmp_path / "two")) == stable(lines(walker_run))
    assert two.success.as_dict() == json.loads((walker_run / "summary.json").read_text())["success"]
    # What evaluate returns is what it wrote: the same values, keys in the file's order.
    assert json.dumps(two.as_dict(), indent=1) + "\n" == (tmp_path / "two" / "summary.json").read_text()


def test_an_idle_worker_takes_the_back_half_of_the_largest_share() -> None:
    bounds = share_bounds(split_for_workers(list(range(10)), 3))
    assert bounds == [0, 3, 3, 6, 6, 10]
    order = [take_next(bounds, 0) for _ in range(4)]  # its own 0, 1, 2, then half of worker 2's 6..9
    assert order == [0, 1, 2, 8] and bounds == [9, 10, 3, 6, 6, 8]
    assert [take_next(bounds, 2) for _ in range(2)] == [6, 7]
    assert take_next(bounds, 2) == 4  # worker 1 has 3 left (3..5), the most: the back half is 4..5
    assert bounds == [9, 10, 3, 4, 5, 6]
    rest = [take_next(bounds, w) for w in (0, 1, 2, 0, 1, 2)]
    assert rest == [9, 3, 5, None, None, None]
    lone = [0, 1]  # one worker, one position
    assert take_next(lone, 0) == 0 and take_next(lone, 0) is None


def test_workers_share_the_plan_exactly_once(root: Path, cfg: Config, walker_run: Path) -> None:
    """Worker 1 starts with nothing, so everything it runs it took from worker 0's share."""
    from objnav.task.dataset import load_split

    plan = select_episodes(load_split(root, TINY), PER_SCENE)
    keys = [episode_key(ep) for ep in plan]
    jobs = [WorkerJob(cfg, root, TINY, keys, cfg.seed, walker, worker_id=w) for w in range(2)]
    records = list(spawned_records(jobs, walker_run / EPISODES_FILE, bounds=[0, len(keys), len(keys), len(keys)]))
    assert sorted(record_key(r) for r in records) == sorted(keys)  # each once, none lost
    assert stable(records) == stable(lines(walker_run))


def test_video_frames_and_still(root: Path, cfg: Config, tmp_path: Path) -> None:
    out = tmp_path / "video"
    run(root, cfg, out, episodes_per_scene=1, video=1)
    first = lines(out)[0]
    gif, png = out / "videos" / f"{first['episode_id']}.gif", out / "videos" / f"{first['episode_id']}.png"
    assert gif.stat().st_size > 0 and png.stat().st_size > 0
    with Image.open(gif) as im:
        assert im.n_frames == first["steps"] + 1  # the start frame, then one per step
        width, height = im.size
    assert height == 14 + 120 and width == 160 + 160 + 120  # caption over RGB | depth | map at 160x120
    with Image.open(png) as still:
        assert still.size == (2 * width, 2 * height)  # enlarged for docs
    topdown = out / "videos" / f"{first['episode_id']}_topdown.png"
    with Image.open(topdown) as plan:
        assert plan.size == (480, 480)
        pixels = np.asarray(plan.convert("RGB")).reshape(-1, 3)
    assert (pixels == np.array(AGENT_RGB)).all(axis=1).any()  # the agent drawn where it ended
    assert len(list((out / "videos").iterdir())) == 3  # only the first episode is recorded


def test_video_of_a_mapping_agent(root: Path, cfg: Config, tmp_path: Path) -> None:
    out = tmp_path / "frontier"
    evaluate("frontier", cfg, TINY, episodes_per_scene=1, out_dir=out, root=root, progress=False, video=1)
    first = lines(out)[0]
    with Image.open(out / "videos" / f"{first['episode_id']}.gif") as im:
        assert im.n_frames == first["steps"] + 1


def test_mp4_video(root: Path, cfg: Config, tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    out = tmp_path / "mp4"
    run(root, cfg, out, episodes_per_scene=1, video=1, video_format="mp4")
    first = lines(out)[0]
    reader = imageio.get_reader(out / "videos" / f"{first['episode_id']}.mp4", format="FFMPEG")
    try:
        assert reader.count_frames() == first["steps"] + 1
    finally:
        reader.close()
    assert not [p for p in (out / "videos").iterdir() if p.name.startswith(".")]  # no temporary left


def test_clear_errors(root: Path, cfg: Config, walker_run: Path, tmp_path: Path) -> None:
    with pytest.raises(EvalError, match="unknown agent 'nope'.*frontier"):
        evaluate("nope", cfg, TINY, out_dir=tmp_path / "a", root=root, progress=False)
    with pytest.raises(EvalError, match="unknown split 'vall'"):
        evaluate("random", cfg, "vall", out_dir=tmp_path / "a", root=root, progress=False)
    with pytest.raises(EvalError, match="checkpoint not found: .*missing.pt"):
        evaluate("random", cfg, TINY, out_dir=tmp_path / "a", root=root, checkpoint=tmp_path / "missing.pt")
    with pytest.raises(EvalError, match="another evaluation.*agent: was 'walker', now 'turn-left'"):
        run(root, cfg, walker_run, factory=turn_left, name="turn-left")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(EvalError, match="not empty and holds no run.json"):
        run(root, cfg, tmp_path / "foreign")
    with pytest.raises(EvalError, match="workers must be >= 1"):
        run(root, cfg, tmp_path / "b", workers=0)
    with pytest.raises(EvalError, match="unknown video format 'avi'"):
        run(root, cfg, tmp_path / "b", video=1, video_format="avi")


def test_training_settings_do_not_make_another_evaluation(root: Path, cfg: Config, walker_run: Path,
                                                          tmp_path: Path) -> None:
    import dataclasses
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(walker_run, copy)
    longer = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, total_frames=cfg.train.total_frames + 1))
    before = lines(copy)
    assert run(root, longer, copy).success.as_dict() == json.loads((walker_run / "summary.json").read_text())["success"]
    assert lines(copy) == before  # nothing ran again
    shorter = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, max_episode_steps=7))
    with pytest.raises(EvalError, match="config.task.max_episode_steps: was"):
        run(root, shorter, copy)


def test_cli_errors_name_the_problem(tmp_path: Path) -> None:
    from objnav.cli import app

    res = CliRunner().invoke(app, ["eval", "--agent", "nope", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "unknown agent 'nope'" in res.output
    res = CliRunner().invoke(app, ["eval", "--agent", "random", "--split", "bad", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "unknown split 'bad'" in res.output


def test_log_reading_rules(tmp_path: Path) -> None:
    log = EpisodeLog(tmp_path / EPISODES_FILE)
    rec = {k: 0 for k in RECORD_FIELDS} | {"episode_id": "e0", "scene_id": "s"}
    log.append(rec)
    log.append(rec | {"episode_id": "e1"})
    with open(log.path, "ab") as fh:
        fh.write(b'{"episode_id": "e2", "sce')
    assert [r["episode_id"] for r in log.read(repair=True)] == ["e0", "e1"]
    log.append(rec | {"episode_id": "e3"})  # after repair the new line starts on its own line
    assert [r["episode_id"] for r in log.read()] == ["e0", "e1", "e3"]
    text = log.path.read_text().splitlines()
    log.path.write_text("\n".join([text[0], "garbage", text[2]]) + "\n")
    with pytest.raises(EvalError, match="line 2 is not a complete episode record"):
        log.read()


def test_plan_order_and_worker_shares(root: Path) -> None:
    from objnav.task.dataset import load_split

    eps = load_split(root, TINY)
    plan = select_episodes(eps, 3)
    houses = episodes_by_scene(eps)
    shuffled = [e for sid in reversed(list(houses)) for e in houses[sid]]  # houses listed the other way
    assert select_episodes(shuffled, 3) == plan
    assert plan == houses[sorted(houses)[0]][:3] + houses[sorted(houses)[1]][:3]
    assert [e.scene_id for e in plan] == sorted(e.scene_id for e in plan)
    shares = split_for_workers(list(range(10)), 3)
    assert shares == [[0, 1, 2], [3, 4, 5], [6, 7, 8, 9]]
    assert split_for_workers([0, 1], 4) == [[0], [1]]
    with pytest.raises(EvalError, match="episodes_per_scene must be >= 1"):
        select_episodes(eps, 0)


def test_table_one_folders_written_before_the_embodiment_section_stay_resumable() -> None:
    """Their run.json holds the body in the old sections; read in today's layout, it is the same run."""
    from objnav.config import to_dict
    from objnav.eval.harness import RUN_IDENTITY, _differences

    folders = sorted((Path(__file__).resolve().parents[1] / "results" / "paper_v1" / "evals").glob("*/run.json"))
    assert folders
    for path in folders:
        old = json.loads(path.read_text())
        assert "embodiment" not in old["config"] and "agent_radius_m" in old["config"]["sim"]
        # Run on dataset v1 with SemExp's 480-cell map and ground-truth perception; the default
        # map grew for v2 and the default perception became the learned segmenter (issue 10).
        same_map = [f"mapping.global_cells={old['config']['mapping']['global_cells']}", "perception.kind=gt"]
        today = {**{k: old[k] for k in RUN_IDENTITY if k != "config"},
                 "config": to_dict(load_config(old["profile"], overrides=same_map))}
        assert _differences(old, today, Config) == [], path
        moved = {**today, "config": {**today["config"], "embodiment": {**today["config"]["embodiment"],
                                                                        "agent_radius_m": 0.2}}}
        assert _differences(old, moved, Config) == ["config.embodiment.agent_radius_m: was 0.18, now 0.2"]
