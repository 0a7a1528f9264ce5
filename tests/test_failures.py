"""Bad files, settings, folders and disks through the CLI: one line, exit 2, nothing lost.

Each test damages one thing, runs the command in this process (typer's runner on the
console script's ``app``) and checks the outcome against its row of the README's failure
table (:func:`failure_helpers.expect`); the folder digests before and after say which
files were written or lost. Worker and kill cases are in ``test_failures_procs.py``.
"""

from __future__ import annotations

import errno
import gzip
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from failure_helpers import (
    CLI_SPLIT,
    copy_root,
    digest,
    error_line,
    eval_args,
    expect,
    invoke,
    readme_rows,
    train_args,
    val_root,
)
from objnav.fileio import LOCK_FILE, folder_lock
from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.task.dataset import content_file, scene_path
from objnav.task.houses import load_cached_navgrid
from objnav.train.checkpoint import LAST_CHECKPOINT

HOUSE = "house_200002"
NOT_CREATED = "none: the output folder is not created"
UNCHANGED = "unchanged (same bytes)"
# The in-process cases of the README table; test_failures_procs.py has the others.
IN_PROCESS_CASES = {
    "glb-truncated", "glb-random-bytes", "episodes-invalid-json", "start-inside-wall", "unknown-category",
    "out-read-only", "data-root-read-only", "eval-disk-full", "train-disk-full", "train-restart",
    "train-workers-0", "train-frames-0", "eval-episodes-0", "train-weights-missing", "experiment-frames-0",
    "checkpoint-random-bytes", "checkpoint-missing", "checkpoint-none", "export-random-bytes", "resume-random-bytes",
    "eval-folder-held",
    "train-folder-held", "stale-lock", "stale-temp-file", "demo-random-bytes", "scenes-truncated-glb",
    "data-stats-no-dataset", "train-device-unavailable", "perception-device-unavailable",
}


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return val_root(tmp_path_factory)


@pytest.fixture
def own_root(root: Path, tmp_path: Path) -> Path:
    return copy_root(root, tmp_path / "data")


def junk(path: Path, size: int = 4096) -> Path:
    path.write_bytes(np.random.default_rng(0).bytes(size))
    return path


def read_only(folder: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder nobody may write into. Permission bits do not bind root, so for root the
    calls that create files or folders under it fail as the kernel fails them (EACCES)."""
    folder.mkdir()
    folder.chmod(0o555)
    if os.geteuid() != 0:
        return folder
    real_mkdir, real_open = os.mkdir, os.open

    def denied(path) -> bool:
        p = Path(os.fsdecode(path)).absolute()
        return folder in p.parents and not p.exists()

    def refuse(path) -> PermissionError:
        return PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(path))

    def mkdir(path, mode=0o777, *args, **kwargs):
        if denied(path):
            raise refuse(path)
        return real_mkdir(path, mode, *args, **kwargs)

    def open_(path, flags, mode=0o777, *args, **kwargs):
        if flags & os.O_CREAT and denied(path):
            raise refuse(path)
        return real_open(path, flags, mode, *args, **kwargs)

    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(os, "open", open_)
    return folder


def full_disk(monkeypatch: pytest.MonkeyPatch, folder: Path, free_bytes: int = 0, only: str | None = None) -> None:
    """Writes under ``folder`` (to files named ``only``, if given) fail with ENOSPC once
    ``free_bytes`` are used up, as on a full disk (a failing write writes nothing)."""
    real_write = os.write
    free = [free_bytes]

    def write(fd, data):
        try:
            path = Path(os.readlink(f"/proc/self/fd/{fd}"))
        except OSError:
            return real_write(fd, data)
        if folder.resolve() in path.parents and (only is None or path.name == only):
            if len(data) > free[0]:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            free[0] -= len(data)
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)


def wall_point(root: Path) -> list[float]:
    """A point of HOUSE inside a wall: a blocked cell between two free cells of one grid row."""
    grid = load_cached_navgrid(scene_path(root, CLI_SPLIT, HOUSE), SimConfig(), Embodiment())
    for r, row in enumerate(grid.navigable):
        free = np.flatnonzero(row)
        gaps = [c for c in range(free.min(), free.max()) if not row[c]] if free.size else []
        if gaps:
            return grid.cell_to_world(np.array([r, gaps[0]])).tolist()
    raise AssertionError("no wall cell found")


def edit_episodes(root: Path, change) -> Path:
    """Apply ``change(doc)`` to HOUSE's episode file (Habitat JSON, gzipped)."""
    path = content_file(root, CLI_SPLIT, HOUSE)
    doc = json.loads(gzip.decompress(path.read_bytes()))
    change(doc)
    path.write_bytes(gzip.compress(json.dumps(doc).encode()))
    return path


def put_start_in_wall(root: Path) -> Path:
    """Move the first start of HOUSE (the one a plan of one episode per house runs) into a wall."""
    x, y = wall_point(root)

    def move(doc: dict) -> None:
        start = doc["episodes"][0]["start_position"]
        start[0], start[2] = x, -y  # Habitat (X, Y, Z) = ours (x, z, -y); the floor height stays

    return edit_episodes(root, move)


def test_every_readme_row_has_a_test() -> None:
    from test_failures_procs import PROCESS_CASES

    assert set(readme_rows()) == IN_PROCESS_CASES | PROCESS_CASES


# ---------------------------------------------------------------- bad dataset files
@pytest.mark.parametrize("case, damage", [
    ("glb-truncated", lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 3])),
    ("glb-random-bytes", lambda p: junk(p, p.stat().st_size)),
])
def test_a_damaged_scene_file(case: str, damage, own_root: Path, tmp_path: Path) -> None:
    glb = scene_path(own_root, CLI_SPLIT, HOUSE)
    damage(glb)
    out = tmp_path / "out"
    expect(case, invoke(eval_args(own_root, out)), NOT_CREATED if digest(out) is None else "written", glb=glb)


def test_invalid_episode_json(own_root: Path, tmp_path: Path) -> None:
    path = content_file(own_root, CLI_SPLIT, HOUSE)
    path.write_bytes(gzip.compress(b'{"episodes": [{"episode_id": '))
    out = tmp_path / "out"
    expect("episodes-invalid-json", invoke(eval_args(own_root, out)), NOT_CREATED if digest(out) is None else "",
           episodes=path)


def test_a_start_inside_a_wall(own_root: Path, tmp_path: Path) -> None:
    path = put_start_in_wall(own_root)
    out = tmp_path / "out"
    expect("start-inside-wall", invoke(eval_args(own_root, out)), NOT_CREATED if digest(out) is None else "",
           episodes=path)


def test_an_unknown_category(own_root: Path, tmp_path: Path) -> None:
    path = edit_episodes(own_root, lambda doc: doc["episodes"][0].update(object_category="unicorn"))
    out = tmp_path / "out"
    expect("unknown-category", invoke(eval_args(own_root, out)), NOT_CREATED if digest(out) is None else "",
           episodes=path)


def test_scenes_show_a_truncated_glb(own_root: Path, tmp_path: Path) -> None:
    glb = scene_path(own_root, CLI_SPLIT, HOUSE)
    glb.write_bytes(glb.read_bytes()[:100])
    png = tmp_path / "pic.png"
    outcome = invoke(["scenes", "show", str(glb), "--out", str(png), "--profile", "cpu"])
    expect("scenes-truncated-glb", outcome, NOT_CREATED if not png.exists() else "", glb=glb)


def test_data_stats_without_a_dataset(tmp_path: Path) -> None:
    expect("data-stats-no-dataset", invoke(["data", "stats", "--root", str(tmp_path)]),
           UNCHANGED if digest(tmp_path) == {} else "", root=tmp_path)


# ---------------------------------------------------------------- folders and disks
def test_a_read_only_out(root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = read_only(tmp_path / "ro", monkeypatch) / "out"
    expect("out-read-only", invoke(eval_args(root, out)), NOT_CREATED if digest(out) is None else "", out=out)


def test_a_read_only_dataset_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ro = read_only(tmp_path / "ro", monkeypatch)
    outcome = invoke(["data", "build", "--root", str(ro / "objnav_v1"), "--split", "val", "--quiet"])
    expect("data-root-read-only", outcome, NOT_CREATED if digest(ro) == {} else "", root=ro / "objnav_v1")


def test_a_disk_that_fills_during_an_evaluation(root: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    assert invoke(eval_args(root, out)).exit_code == 0
    before = digest(out)
    # Room for the lock and run.json (rewritten, same bytes), none for the next episode's line.
    full_disk(monkeypatch, out, free_bytes=len((out / "run.json").read_bytes()) + 16)
    outcome = invoke(eval_args(root, out, episodes=2))
    expect("eval-disk-full", outcome, UNCHANGED if digest(out) == before else "", out=out)


def test_a_disk_full_before_the_first_checkpoint_then_the_same_command(root: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    args = train_args(root, out, "train.houses=1")
    with monkeypatch.context() as patch:
        full_disk(patch, out, only="metrics.csv")
        failed = invoke(args)
    left = sorted(digest(out))
    expect("train-disk-full", failed, "config.yaml, metrics.csv (header only); no last.pt"
           if left == ["config.yaml", "metrics.csv"] and len((out / "metrics.csv").read_text().splitlines()) == 1
           else str(left), out=out)
    stale = out / ".last.k2j3h4g5.tmp.pt"  # what a kill during a checkpoint write leaves
    junk(stale)
    again = invoke(args)
    files = sorted(digest(out))
    expect("train-restart", again, "the run's files; the stale temporary is gone"
           if LAST_CHECKPOINT in files and stale.name not in files else str(files), out=out)
    assert "starting again" in again.output


def test_bad_training_and_evaluation_settings(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    for case, option in (("train-workers-0", ["--workers", "0"]), ("train-frames-0", ["--frames", "0"])):
        args = train_args(root, out)
        flag = args.index(option[0])
        args[flag + 1] = option[1]
        expect(case, invoke(args), NOT_CREATED if digest(out) is None else "")
    evaluation = tmp_path / "eval"
    expect("eval-episodes-0", invoke(eval_args(root, evaluation, episodes=0)),
           NOT_CREATED if digest(evaluation) is None else "")
    weights = tmp_path / "no_such_segmenter.pt"  # read before the worker processes start, not in each of them
    outcome = invoke(train_args(root, out, "perception.kind=learned", f"perception.weights={weights}",
                                "train.houses=all", workers=2))
    expect("train-weights-missing", outcome, NOT_CREATED if digest(out) is None else "", weights=weights)
    results, runs = tmp_path / "results", tmp_path / "runs"
    outcome = invoke(["experiment", "table1", "--frames", "0", "--out", str(results), "--runs", str(runs),
                      "--root", str(root), "--quiet"])
    expect("experiment-frames-0", outcome, NOT_CREATED if digest(results) is None and digest(runs) is None else "")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine's torch has a CUDA GPU, so cuda is no bad input")
def test_a_gpu_this_torch_cannot_use_is_one_line_before_anything_runs(root: Path, tmp_path: Path) -> None:
    """train.device / perception.train.device = cuda with a CPU-only torch (or no GPU): refused
    before the output folder, the dataset or an hour of renders (not a traceback later)."""
    out = tmp_path / "run"
    expect("train-device-unavailable", invoke(train_args(root, out, "train.device=cuda")),
           NOT_CREATED if digest(out) is None else "")
    weights = tmp_path / "models" / "segmenter.pt"
    outcome = invoke(["perception", "train", "--out", str(weights), "--data", str(tmp_path / "no_dataset"), "--quiet",
                      "perception.train.device=cuda"])
    expect("perception-device-unavailable", outcome,
           NOT_CREATED if digest(weights.parent) is None and digest(tmp_path / "no_dataset") is None else "")


@pytest.mark.parametrize("args", [
    ["experiment", "table1", "--episodes-per-scene", "0"],
    ["experiment", "table1", "--workers", "0"],
    ["demo", "--workers", "0"],
    ["demo", "--episodes-per-scene", "-1"],
    ["critic-check", "runs/none", "--episodes-per-scene", "0"],
])
def test_a_count_below_one_names_its_flag_in_every_command(args: list[str], tmp_path: Path) -> None:
    """The eval-episodes-0 row's message, from the other commands that take these counts."""
    out = tmp_path / "out"
    outcome = invoke([*args, "--out", str(out)])
    assert outcome.exit_code == 2
    assert error_line(outcome) == f"error: {args[-2]} {args[-1]}: must be >= 1"
    assert not out.exists()


# ---------------------------------------------------------------- checkpoints

def test_random_bytes_and_missing_or_no_checkpoints(root: Path, tmp_path: Path) -> None:
    bad, missing, out = junk(tmp_path / "junk.pt"), tmp_path / "missing.pt", tmp_path / "out"
    drq = ["--agent", "drq"]
    expect("checkpoint-random-bytes", invoke(eval_args(root, out, *drq, "--checkpoint", str(bad))),
           NOT_CREATED if digest(out) is None else "", ckpt=bad)
    expect("checkpoint-missing", invoke(eval_args(root, out, *drq, "--checkpoint", str(missing))),
           NOT_CREATED if digest(out) is None else "", ckpt=missing)
    expect("checkpoint-none", invoke(eval_args(root, out, *drq)), NOT_CREATED if digest(out) is None else "")
    policy = tmp_path / "policy.pt"
    expect("export-random-bytes", invoke(["export", "--checkpoint", str(bad), "--out", str(policy)]),
           NOT_CREATED if not policy.exists() else "", ckpt=bad)
    run = tmp_path / "run"
    run.mkdir()
    last = junk(run / LAST_CHECKPOINT)
    before = digest(run)
    expect("resume-random-bytes", invoke(["train", "--agent", "drq", "--out", str(run), "--resume", "--quiet"]),
           UNCHANGED if digest(run) == before else "", ckpt=last)
    demo = tmp_path / "demo"
    outcome = invoke(["demo", "--checkpoint", str(bad), "--out", str(demo), "--root", str(root),
                      "--episodes-per-scene", "1", "--workers", "1"])
    expect("demo-random-bytes", outcome, NOT_CREATED if digest(demo) is None else "", ckpt=bad)


# ---------------------------------------------------------------- locks and leftovers
def test_a_held_folder_is_refused_with_the_holders_pid(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    with folder_lock(out):  # a second open of the lock conflicts even within one process (flock)
        before = digest(out)
        held = invoke(eval_args(root, out))
        assert f"process {os.getpid()}" in held.stderr
        expect("eval-folder-held", held, UNCHANGED if digest(out) == before else "", out=out)
        held = invoke(train_args(root, out))
        expect("train-folder-held", held, UNCHANGED if digest(out) == before else "", out=out)
    assert digest(out) is None  # the holder made the folder and wrote nothing: both are gone


def test_lock_holder_names_the_live_holder_only(tmp_path: Path) -> None:
    import subprocess
    import sys

    from objnav.fileio import lock_holder

    out = tmp_path / "out"
    assert lock_holder(out) is None  # no folder
    with folder_lock(out):
        assert lock_holder(out) == os.getpid()
    assert lock_holder(out) is None  # released: the file and the folder are gone
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    (out / LOCK_FILE).write_text(dead.stdout)  # left by a run that was killed
    assert lock_holder(out) is None
    (out / LOCK_FILE).write_text(f"{os.getpid()}\n")  # a live pid, but nobody holds the lock
    assert lock_holder(out) is None or not Path("/proc/locks").exists()


def test_a_stale_lock_is_taken_over_and_stale_temporaries_are_swept(root: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    (out / LOCK_FILE).write_text(dead.stdout)  # left by a run that was killed
    outcome = invoke(eval_args(root, out))
    expect("stale-lock", outcome, "the run's files; the lock is gone"
           if "summary.json" in digest(out) and LOCK_FILE not in digest(out) else str(digest(out)))
    temp = out / ".summary.x7y8z9w0.tmp.json"
    temp.write_text("{")
    rerun = invoke(eval_args(root, out))
    expect("stale-temp-file", rerun, "the run's files; the temporary is gone"
           if not temp.exists() and "summary.json" in digest(out) else str(digest(out)))
