"""A user's folder on the command line: eval leaves it untouched, bad files are one-line errors,
episodes from `episodes make` read back through habitat-lab, and gymnasium's wrapped env works."""

from __future__ import annotations

import gzip
import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

import objnav.task  # noqa: F401  (registers objnav/ObjectNav-v0)
from objnav.agents.episode import run_episode
from objnav.agents.registry import make_agent
from objnav.cli import app
from objnav.train.config import load_config
from objnav.sim.glb import read_glb, write_glb
from objnav.sim.gltf_labels import UnknownCategoryWarning
from objnav.sim.scene_source import SceneSettings
from objnav.task.episode_types import from_habitat_position, quaternion_to_heading
from objnav.task.episodes import load_episodes
from user_scene_helpers import (SCENE, SCENE_ID, chair_episodes, habitat_position, write_hm3d_scene,
                                write_labelled_glb, write_objectnav_v2)

runner = CliRunner()
HABITAT_READER = Path(__file__).parent / "habitat_lab_reader" / "read_with_habitat_lab.py"


def _tree_digest(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _user_folder(tmp_path: Path, episodes=None) -> tuple[Path, Path, Path]:
    data = tmp_path / "data"
    scenes = write_hm3d_scene(data)
    eps, goals = chair_episodes()
    split = write_objectnav_v2(data, episodes if episodes is not None else eps, goals)
    return data, scenes, split


def test_eval_on_a_users_folder_leaves_it_byte_identical(tmp_path: Path) -> None:
    data, scenes, split = _user_folder(tmp_path)
    before = _tree_digest(data)
    out = tmp_path / "run"
    result = runner.invoke(app, ["eval", "--agent", "random", "--scenes", str(scenes), "--episodes",
                                 str(split.parent), "--out", str(out), "--quiet", "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert _tree_digest(data) == before  # nothing written, changed or added in the user's folders
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["split"] == "val"
    # The chair goal lists view points, the tv_monitor goal none: one of each region kind.
    assert summary["success_region"] == {"instances": 1, "view_points": 1}
    assert "success regions" in (out / "summary.md").read_text()
    checked = {e.episode_id: e for e in load_episodes(out / "episodes.checked.json.gz")}
    assert checked["1"].object_category == "tv" and np.isfinite(checked["1"].geodesic_distance)
    assert checked["0"].geodesic_distance == 1.0  # given in the file: kept
    assert "warning: " in result.output and "piano" in result.output
    # The same folder with other inputs is another run: refused, naming what changed.
    other = runner.invoke(app, ["eval", "--agent", "random", "--scenes", str(scenes), "--episodes", str(split.parent),
                                "--out", str(out), "--quiet", "--success-region", "instances"])
    assert "scenes.success_region: was 'auto', now 'instances'" in _error_line(other)


def test_eval_root_never_generates_into_a_folder_with_other_data(tmp_path: Path) -> None:
    folder = tmp_path / "mine"
    folder.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        write_labelled_glb(folder / "house.glb")
    before = _tree_digest(folder)
    result = runner.invoke(app, ["eval", "--agent", "random", "--root", str(folder), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "holds other files" in result.output and str(folder) in result.output
    assert _tree_digest(folder) == before


def _error_line(result) -> str:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = [ln for ln in result.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, result.output
    return lines[0]


def test_bad_files_are_one_line_errors_naming_file_and_field(tmp_path: Path) -> None:
    data, scenes, split = _user_folder(tmp_path)
    glb = scenes / SCENE_ID
    semantic = glb.with_name(f"{SCENE}.semantic.glb")

    def evaluate(*extra: str):
        return runner.invoke(app, ["eval", "--agent", "random", "--scenes", str(scenes), "--episodes", str(split),
                                   "--out", str(tmp_path / "out"), "--overwrite", "--quiet", *extra])

    good = semantic.read_bytes()
    semantic.write_bytes(good[:-100])  # truncated glb
    line = _error_line(evaluate())
    assert "TESTscene.semantic.glb" in line and "truncated" in line and "scene_id" in line
    semantic.write_bytes(good)

    labelless = tmp_path / "bare.glb"  # a valid glb without any label: the labelled one, extras removed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        write_labelled_glb(labelless)
    doc = read_glb(labelless)
    for node in doc.doc["nodes"]:
        node.pop("extras", None)
    labelless.write_bytes(write_glb(doc.doc, doc.buffers[0]))
    line = _error_line(runner.invoke(app, ["scenes", "show", str(labelless), "--out", str(tmp_path / "p.png")]))
    assert "bare.glb" in line and "no labels at all" in line and "'category'" in line

    content = split.parent / "content" / f"{SCENE}.json.gz"
    raw = json.loads(gzip.open(content, "rt").read())

    def rewrite(mutate) -> None:
        doc = json.loads(json.dumps(raw))
        mutate(doc)
        with gzip.open(content, "wt") as f:
            json.dump(doc, f)

    rewrite(lambda d: d["episodes"][0].update(start_position=habitat_position(3.0, 0.5)))  # inside the piano
    line = _error_line(evaluate())
    assert "TESTscene.json.gz" in line and "episode '0'" in line and "'start_position'" in line and "off the navigable" in line

    rewrite(lambda d: d["episodes"][0].update(start_position=habitat_position(2.0, 2.5, 2.6)))  # a storey up
    line = _error_line(evaluate())
    assert "episode '0'" in line and "'start_position'" in line and "not the floor" in line

    rewrite(lambda d: (d["episodes"][0].update(object_category="toilet"),
                       d["goals_by_category"].update({f"{SCENE}.basis.glb_toilet": [
                           {"object_id": 99, "object_category": "toilet", "position": [1, 0, -1]}]})))
    line = _error_line(evaluate())
    assert "episode '0'" in line and "'object_category'" in line and "no reachable 'toilet'" in line

    with gzip.open(content, "wt") as f:
        f.write('{"episodes": [ {"episode_id": ')  # malformed JSON
    line = _error_line(evaluate())
    assert "TESTscene.json.gz" in line and "not a readable JSON episode file" in line

    bad_map = runner.invoke(app, ["eval", "--agent", "random", "--scenes", str(scenes), "--episodes", str(split),
                                  "--out", str(tmp_path / "out"), "--category-map", str(tmp_path / "none.yaml")])
    assert "none.yaml" in _error_line(bad_map)


def _habitat_python() -> str | None:
    if os.environ.get("OBJNAV_HABITAT_PYTHON"):
        return os.environ["OBJNAV_HABITAT_PYTHON"]
    spec = importlib.util.find_spec("habitat")
    return sys.executable if spec is not None and spec.origin is not None else None  # not a bare folder


@pytest.mark.skipif(_habitat_python() is None, reason="habitat-lab is not installed here: set OBJNAV_HABITAT_PYTHON "
                    "to a Python that has it (python3.11 -m venv V && V/bin/pip install habitat-lab)")
def test_episodes_make_reads_back_through_habitat_lab(tmp_path: Path) -> None:
    scenes = tmp_path / "scenes"
    (scenes / "a").mkdir(parents=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        write_labelled_glb(scenes / "a" / "house.glb")
    (tmp_path / "names.csv").write_text("armchair,chair\noffice chair,chair\n")
    out = tmp_path / "eps.json.gz"
    result = runner.invoke(app, ["episodes", "make", "--scenes", str(scenes), "--out", str(out), "--per-scene", "4",
                                 "--category-map", str(tmp_path / "names.csv")])
    assert result.exit_code == 0, result.output
    ours = load_episodes(out)
    seen = json.loads(subprocess.run([_habitat_python(), str(HABITAT_READER), str(out), "/scenes"], check=True,
                                     capture_output=True, text=True, timeout=300).stdout.strip().splitlines()[-1])
    assert seen["episodes"] == len(ours) == 4
    assert seen["scene_ids"] == ["/scenes/a/house.glb"]
    assert set(seen["categories"]) == {e.object_category for e in ours}
    assert seen["task_ids"] == {"chair": 0, "couch": 1, "potted plant": 2, "bed": 3, "toilet": 4, "tv": 5}
    first, ep = seen["first"], ours[0]
    assert first["goals_key"] == f"house.glb_{ep.object_category}"
    assert np.allclose(from_habitat_position(first["start_position"]), ep.start_position, atol=1e-5)
    assert quaternion_to_heading(first["start_rotation"]) == pytest.approx(ep.start_heading, abs=1e-5)
    assert first["geodesic_distance"] == pytest.approx(ep.geodesic_distance, abs=1e-5)
    goal = ep.goals[0]
    assert first["goal_object_id"] == goal.object_id and first["view_points"] == len(goal.view_points) > 0
    assert np.allclose(from_habitat_position(first["view_point"]), goal.view_points[0].position, atol=1e-5)
    assert first["iou"] == pytest.approx(goal.view_points[0].iou, abs=1e-5)


def test_gymnasium_make_passes_check_env_and_runs_a_frontier_episode(tmp_path: Path) -> None:
    data, scenes, split = _user_folder(tmp_path)
    cfg = load_config("cpu")
    settings = SceneSettings()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        eps = load_episodes(split)
        env = gymnasium.make("objnav/ObjectNav-v0", episodes=eps, scenes_dir=scenes, sim_cfg=cfg.sim,
                             task_cfg=cfg.task, body=cfg.embodiment, scene_settings=settings)
        assert env.unwrapped is not env  # wrapped (order enforcing, env checker)
        check_env(env.unwrapped, skip_render_check=True)  # as gymnasium asks: the raw env
        agent = make_agent("frontier", cfg, 0)
        info = run_episode(env, agent, cfg.mapping, options={"episode_index": 1}, seed=0)
        assert info["episode_id"] == "1" and info["steps"] >= 1 and np.isfinite(info["dts"])
        oracle = run_episode(env, make_agent("oracle", cfg, 0), cfg.mapping, options={"episode_index": 1}, seed=0)
        assert oracle["success"]
        env.close()
        venv = gymnasium.make_vec("objnav/ObjectNav-v0", num_envs=2, episodes=eps, scenes_dir=scenes,
                                  sim_cfg=cfg.sim, asynchronous=False, scene_settings=settings)
        # Each sub-env gets its own share of the episodes (as make_vector_env), not a copy of all of them.
        shares = [[e.episode_id for e in sub.unwrapped.episodes] for sub in venv.envs]
        assert shares == [["0"], ["1"]]
        venv.close()


def test_train_on_a_users_scenes_and_episodes(tmp_path: Path) -> None:
    """``objnav train --scenes --episodes`` end to end: the run is written, its printed totals are
    its metrics log's last row, and the user's folder is left byte for byte."""
    from objnav.train.metrics_log import read_metrics
    from train_helpers import TINY

    data, scenes, split = _user_folder(tmp_path)
    before = _tree_digest(data)
    run = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        result = runner.invoke(app, ["train", "--agent", "drq", "--out", str(run), "--scenes", str(scenes),
                                     "--episodes", str(split), "--quiet", "--no-tensorboard", *TINY,
                                     "train.total_frames=120", "train.eval_every_frames=0", "train.workers=1",
                                     "drq.seed_decisions=4"])
    assert result.exit_code == 0, result.output
    last = read_metrics(run / "metrics.csv")[-1]
    assert last["frames"] >= 120 and last["episodes"] >= 1
    assert (f"drq: {last['frames']} frames, {last['episodes']} episodes, {last['decisions']} decisions, "
            f"{last['updates']} updates in ") in result.output
    assert f"wrote {run / 'last.pt'} (the run's result), {run / 'metrics.csv'}, {run / 'learning_curve.png'}" in result.output
    assert (run / "last.pt").is_file() and (run / "episodes.checked.json.gz").is_file()
    assert _tree_digest(data) == before


def test_demo_on_a_users_folder(tmp_path: Path) -> None:
    """The committed DrQ policy and the baselines on a user's scene; a second demo into the same
    --out replaces its own folders, and the user's folder is left byte for byte."""
    from objnav.cli.demo import _check_own_folder

    data, scenes, split = _user_folder(tmp_path)
    before = _tree_digest(data)

    result = runner.invoke(app, ["demo", "--scenes", str(scenes), "--episodes", str(split), "--out", str(tmp_path / "d"),
                                 "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "| drq" in result.output and "| random" in result.output and "| frontier" in result.output
    for agent in ("drq", "random", "frontier"):
        summary = json.loads((tmp_path / "d" / agent / "summary.json").read_text())
        assert summary["episodes"] == 1 and summary["command"].split()[:2] == ["objnav", "demo"]
        _check_own_folder(tmp_path / "d" / agent)  # its own folders: a second demo may replace them
    assert _tree_digest(data) == before


def test_demo_refuses_a_missing_checkpoint_and_another_commands_evaluation(tmp_path: Path) -> None:
    """A --checkpoint the user named must exist (only the committed one may be missing), and the
    demo never replaces an evaluation it did not make; both are refused before anything runs."""
    data, scenes, split = _user_folder(tmp_path)
    user = ["--scenes", str(scenes), "--episodes", str(split), "--workers", "1"]
    out = tmp_path / "d"
    missing = runner.invoke(app, ["demo", *user, "--out", str(out), "--checkpoint", str(tmp_path / "typo.pt")])
    assert missing.exit_code == 2 and not out.exists(), missing.output
    assert missing.output.startswith("error: --checkpoint ") and "typo.pt: not found" in missing.output
    assert len(missing.output.strip().splitlines()) == 1
    evaluation = runner.invoke(app, ["eval", "--agent", "random", *user, "--out", str(out / "random")])
    assert evaluation.exit_code == 0, evaluation.output
    kept = _tree_digest(out)
    refused = runner.invoke(app, ["demo", *user, "--out", str(out)])
    assert refused.exit_code == 2, refused.output
    assert f"{out / 'random'} holds an evaluation that objnav demo did not make" in " ".join(refused.output.split())
    assert _tree_digest(out) == kept and sorted(p.name for p in out.iterdir()) == ["random"]  # nothing ran


def test_episodes_makes_default_is_the_samplers() -> None:
    """The CLI states ``--per-scene``'s default as a literal (the sampler's module loads the
    simulator, which the command line's start does without), so this keeps the two in step."""
    import inspect

    from objnav.cli.scenes_user import episodes_make
    from objnav.task.episode_sampling import DEFAULT_EPISODES_PER_SCENE, make_episodes

    assert inspect.signature(episodes_make).parameters["per_scene"].default.default == DEFAULT_EPISODES_PER_SCENE
    assert inspect.signature(make_episodes).parameters["episodes_per_scene"].default == DEFAULT_EPISODES_PER_SCENE
