"""Worker processes through the CLI: their errors, their deaths, and their parent's death.

These run ``python -m objnav.cli`` as its own process (spawned workers, ``kill -9``) and
check the outcome against the README's failure table like ``test_failures.py``.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from failure_helpers import (
    copy_root,
    digest,
    eval_args,
    expect,
    run_cli,
    start_cli,
    train_args,
    val_root,
    wait_for_workers,
    wait_gone,
    Outcome,
)
from objnav.embodiment import AGENT_RADIUS_M
from test_failures import put_start_in_wall

PROCESS_CASES = {"worker-user-error", "eval-worker-killed", "train-worker-killed", "eval-parent-killed",
                 "train-parent-killed"}
LONG_EVAL = ["task.max_episode_steps=400"]  # later overrides win: episodes long enough to be caught running
TRAIN_PROCESSES = ["train.pool=process", "train.houses=2"]
RADIUS_STEP_M = 0.05  # a larger robot: the dataset's cached grids do not apply, each worker builds its own

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return val_root(tmp_path_factory)


def finish(proc) -> Outcome:
    stdout, stderr = proc.communicate(timeout=600)
    return Outcome(proc.returncode, stderr, stdout + stderr)


def test_a_user_error_in_a_worker_arrives_as_its_line(root: Path, tmp_path: Path) -> None:
    own = copy_root(root, tmp_path / "data")
    put_start_in_wall(own)
    out = tmp_path / "out"
    outcome = run_cli(eval_args(own, out, "--workers", "2", f"embodiment.agent_radius_m={AGENT_RADIUS_M + RADIUS_STEP_M}"))
    files = digest(out) or {}
    expect("worker-user-error", outcome, "run.json and the other houses' finished episodes"
           if "run.json" in files and "summary.json" not in files else str(files), out=out)


def test_a_killed_eval_worker_is_one_line_and_the_same_command_resumes(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = eval_args(root, out, "--workers", "2", episodes=2)
    proc = start_cli(args + LONG_EVAL)
    victim = wait_for_workers(proc, 2)[0]
    os.kill(victim, signal.SIGKILL)
    outcome = finish(proc)
    files = digest(out) or {}
    expect("eval-worker-killed", outcome, "run.json and the finished episodes; the same command resumes"
           if "run.json" in files and "summary.json" not in files else str(files), out=out)
    assert run_cli(args + LONG_EVAL).exit_code == 0 and (out / "summary.json").is_file()


def test_a_killed_training_worker_is_one_line(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start_cli(train_args(root, out, *TRAIN_PROCESSES, frames=400, workers=2))
    victim = wait_for_workers(proc, 2)[-1]
    os.kill(victim, signal.SIGKILL)
    outcome = finish(proc)
    files = sorted(digest(out) or {})
    expect("train-worker-killed", outcome, "config.yaml, metrics.csv; no last.pt: the same command starts again"
           if files == ["config.yaml", "metrics.csv"] else str(files), out=out)


@pytest.mark.parametrize("case, command", [
    ("eval-parent-killed", lambda root, out: eval_args(root, out, "--workers", "2", episodes=20) + LONG_EVAL),
    ("train-parent-killed", lambda root, out: train_args(root, out, *TRAIN_PROCESSES, frames=10_000, workers=2)),
])
def test_workers_exit_when_their_parent_is_killed(case: str, command, root: Path, tmp_path: Path) -> None:
    proc = start_cli(command(root, tmp_path / "out"))
    workers = wait_for_workers(proc, 2)
    os.kill(proc.pid, signal.SIGKILL)
    left = wait_gone(workers)
    for pid in left:  # do not leave them behind if the test fails (they hold its output pipes too)
        os.kill(pid, signal.SIGKILL)
    expect(case, finish(proc), "the workers are gone" if not left else f"still running: {left}")
