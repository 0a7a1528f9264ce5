"""Worker processes through the CLI: their errors, their deaths, and their parent's death.

These run ``python -m objnav.cli`` as its own process (spawned workers, ``kill -9``) and
check the outcome against the README's failure table like ``test_failures.py``.
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import signal
import time
from pathlib import Path

import pytest

from failure_helpers import (
    PROCESS_START_S,
    copy_root,
    descendants,
    digest,
    eval_args,
    expect,
    invoke,
    run_cli,
    signal_set,
    start_cli,
    train_args,
    val_root,
    wait_for,
    wait_for_workers,
    wait_gone,
    Outcome,
)
from objnav.checkpoints import read_checkpoint
from objnav.embodiment import AGENT_RADIUS_M
from objnav.eval.plan import select_episodes
from objnav.procs import leave_signals_to_parent, start_worker
from objnav.task.dataset import load_split
from objnav.train.checkpoint import LAST_CHECKPOINT
from objnav.train.metrics_log import read_metrics
from test_failures import put_start_in_wall
from train_helpers import VOLATILE, assert_same

PROCESS_CASES = {"worker-user-error", "eval-worker-killed", "train-worker-killed", "eval-parent-killed",
                 "train-parent-killed", "train-stopped", "train-terminated", "eval-stopped", "eval-terminated",
                 "eval-terminated-ray", "train-terminated-ray"}
LONG_EVAL = ["task.max_episode_steps=400"]  # later overrides win: episodes long enough to be caught running
TRAIN_PROCESSES = ["train.pool=process", "train.houses=2"]
STOP_FRAMES = 400  # many rounds: a run stopped in its first has more to do
STOP_EPISODES = 4  # per house: 20 episodes of up to 400 steps, still running when the signal comes
STOPPED = "config.yaml, last.pt, metrics.csv: last.pt holds the state after the last row's round"
SECOND_SIGNAL_S = 1.0  # two signals at once would be taken as one: the first is handled before the second
RADIUS_STEP_M = 0.05  # a larger robot: the dataset's cached grids do not apply, each worker builds its own

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                               reason="Ray is not installed (pip install 'objnav[ray]')")

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return val_root(tmp_path_factory)


def finish(proc) -> Outcome:
    stdout, stderr = proc.communicate(timeout=600)
    return Outcome(proc.returncode, stderr, stdout + stderr)


def signal_the_group(args: list[str], sig: signal.Signals, parent: str) -> tuple[Outcome, list[int]]:
    """Run the CLI as a terminal's job, and once both workers ignore the stop signals and the
    parent handles SIGTERM, send ``sig`` to the whole group (a Ctrl-C, a scheduler's stop);
    the outcome and the workers' pids."""
    proc = start_cli(args, own_group=True)
    workers = wait_for_workers(proc, 2)
    wait_for(lambda: all({signal.SIGINT, signal.SIGTERM} <= signal_set(w, "SigIgn") for w in workers),
             "the workers ignore SIGINT and SIGTERM")
    wait_for(lambda: signal.SIGTERM in signal_set(proc.pid, "SigCgt"), f"{parent} handles SIGTERM")
    os.killpg(proc.pid, sig)
    return finish(proc), workers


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


@pytest.mark.parametrize("case, sig", [("eval-stopped", signal.SIGINT), ("eval-terminated", signal.SIGTERM)])
def test_a_stop_signal_to_the_group_ends_an_evaluation_keeping_its_episodes(case: str, sig: signal.Signals,
                                                                           root: Path, tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM to the whole group while episodes run: the parent ends its workers,
    says how many episodes are kept, and exits 130; the same command then finishes the
    plan (checked for SIGTERM; both signals take the same path)."""
    out = tmp_path / "out"
    args = eval_args(root, out, "--workers", "2", episodes=STOP_EPISODES) + LONG_EVAL
    outcome, workers = signal_the_group(args, sig, "the evaluation")
    expect_stopped_eval(case, outcome, root, out)
    assert wait_gone(workers) == [], "the workers are gone"
    if sig == signal.SIGTERM:
        assert run_cli(args).exit_code == 0 and (out / "summary.json").is_file()


def expect_stopped_eval(case: str, outcome: Outcome, root: Path, out: Path) -> None:
    """The line that says how many of the planned episodes are kept, and the README's row."""
    line = next((x for x in outcome.stderr.splitlines() if x.startswith("interrupted: ")), None)
    kept = len((out / "episodes.jsonl").read_text().splitlines()) if (out / "episodes.jsonl").exists() else 0
    planned = len(select_episodes(load_split(root, "val"), STOP_EPISODES))
    assert line == (f"interrupted: {kept} of {planned} episodes "
                    f"are in {out / 'episodes.jsonl'}; run the same command again to continue"), outcome.output
    files = digest(out) or {}
    expect(case, outcome, "run.json and the finished episodes; the same command resumes"
           if "run.json" in files and "summary.json" not in files else str(files), out=out)


@needs_ray
def test_a_scheduler_sigterm_ends_an_evaluation_on_ray_as_without_it(root: Path, tmp_path: Path) -> None:
    """``ray.init`` replaces the driver's SIGTERM handler with its own, which ended the run at
    once: no line, exit 1, and Ray's dashboard and runtime-env agents left running. The run's
    handler is put back, so the evaluation says what it kept, and nothing it started stays."""
    out = tmp_path / "out"
    log = out / "episodes.jsonl"
    proc = start_cli(eval_args(root, out, "--workers", "2", "--backend", "ray", episodes=STOP_EPISODES) + LONG_EVAL,
                     own_group=True)
    wait_for(lambda: proc.poll() is not None or (log.is_file() and log.read_text().count("\n") >= 1),
             "a first episode logged")
    started = descendants(proc.pid)  # Ray's head processes, its agents, the actors
    os.killpg(proc.pid, signal.SIGTERM)
    outcome = finish(proc)
    assert "SIGTERM received" not in outcome.stderr, outcome.stderr  # Ray's handler's report
    expect_stopped_eval("eval-terminated-ray", outcome, root, out)
    left = wait_gone(started)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == [], f"still running: {left}"


def expect_stopped_training(case: str, sig: signal.Signals, outcome: Outcome, out: Path):
    """The stop's two lines, and the README's row: last.pt holds the last row's round. The
    checkpoint and the rows."""
    assert f"{sig.name}: stopping after the round in progress" in outcome.stderr, outcome.output
    files = sorted(digest(out) or {})
    rows = read_metrics(out / "metrics.csv") if "metrics.csv" in files else []
    ckpt = read_checkpoint(out / LAST_CHECKPOINT) if "last.pt" in files else None
    at_last_row = ckpt is not None and rows and ckpt.frames == rows[-1]["frames"] < STOP_FRAMES
    expect(case, outcome, STOPPED if files == ["config.yaml", "last.pt", "metrics.csv"] and at_last_row
           else f"{files}, rows {[r['frames'] for r in rows]}, last.pt at {ckpt and ckpt.frames}", out=out)
    assert f"{sig.name}: saved {out / LAST_CHECKPOINT} at {ckpt.frames} frames (continue with --resume)" \
        in outcome.output, outcome.output
    return ckpt, rows


@pytest.mark.parametrize("case, sig", [("train-stopped", signal.SIGINT), ("train-terminated", signal.SIGTERM)])
def test_a_stop_signal_to_the_group_finishes_the_round_and_saves_it(case: str, sig: signal.Signals, root: Path,
                                                                    tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) or a scheduler's SIGTERM to the whole process group, workers included,
    in the first round: that round is learnt, logged and saved, and for SIGINT the saved
    state is checked against a run given exactly those frames (with the existing resume
    test, --resume then repeats the uninterrupted run)."""
    out = tmp_path / "run"
    outcome, _ = signal_the_group(train_args(root, out, *TRAIN_PROCESSES, frames=STOP_FRAMES, workers=2), sig,
                                  "the trainer")
    ckpt, rows = expect_stopped_training(case, sig, outcome, out)
    if sig != signal.SIGINT:
        return
    # The same state as a run given exactly those frames that ended there by itself (inline:
    # results do not depend on the pool), the trainer's global generators included (seeded
    # from the run's seed; the inline pool leaves them as its episodes found them).
    ref = tmp_path / "ref"
    assert invoke(train_args(root, ref, "train.pool=inline", "train.houses=2", frames=ckpt.frames,
                             workers=2)).exit_code == 0
    whole = read_checkpoint(ref / LAST_CHECKPOINT)
    for key in ("learner", "learner_extra", "streams", "recent", "acting", "rng"):
        assert_same(getattr(whole, key), getattr(ckpt, key), key)
    ref_rows = read_metrics(ref / "metrics.csv")
    for key in ("frames", "decisions", "episodes", "updates", "train_return", "critic_loss", "alpha"):
        assert [r[key] for r in ref_rows] == [r[key] for r in rows], key
    schedule = VOLATILE + ("next_eval", "next_checkpoint")
    assert {k: v for k, v in whole.counters.items() if k not in schedule} == \
        {k: v for k, v in ckpt.counters.items() if k not in schedule}


@needs_ray
def test_a_scheduler_sigterm_finishes_a_round_on_ray_and_saves_it(root: Path, tmp_path: Path) -> None:
    """The same stop on Ray's actors: the round in progress still finishes on them (Ray's
    head processes hold the signal blocked), last.pt is saved, and no Ray process stays."""
    out = tmp_path / "run"
    proc = start_cli(train_args(root, out, "train.houses=2", "--backend", "ray", frames=STOP_FRAMES, workers=2),
                     own_group=True)
    # A first row: the loop runs, with its stop handler in place of Ray's.
    wait_for(lambda: proc.poll() is not None or (out / "metrics.csv").is_file()
             and len(read_metrics(out / "metrics.csv")) >= 1, "a first round logged")
    started = descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGTERM)
    outcome = finish(proc)
    assert "SIGTERM received" not in outcome.stderr, outcome.stderr
    expect_stopped_training("train-terminated-ray", signal.SIGTERM, outcome, out)
    left = wait_gone(started)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == [], f"still running: {left}"


def test_a_second_signal_in_a_periodic_evaluation_says_what_last_pt_holds(root: Path, tmp_path: Path) -> None:
    """Ctrl-C twice while a training run evaluates: the round in progress is lost (the README:
    a second signal stops at once), and the run's own line says so and what last.pt holds,
    not the evaluation's (that line tells to rerun the same command, which would not
    continue this evaluation)."""
    out = tmp_path / "run"
    args = train_args(root, out, "train.houses=2", frames=STOP_FRAMES * 10, workers=2) + [
        "task.max_episode_steps=100",  # short rounds; the evaluation's workers still take seconds to start
        "train.eval_every_frames=1", "train.checkpoint_every_frames=1", "train.eval_episodes_per_scene=1"]
    proc = start_cli(args, own_group=True)
    # The second evaluation: the first round's checkpoint is written (after its evaluation).
    wait_for(lambda: proc.poll() is not None or (out / "eval").is_dir() and len(list((out / "eval").iterdir())) >= 2,
             "a second periodic evaluation")
    for _ in range(2):
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(SECOND_SIGNAL_S)
    outcome = finish(proc)
    assert outcome.exit_code == 130, outcome.output
    saved = read_checkpoint(out / LAST_CHECKPOINT).frames
    lines = [x for x in outcome.stderr.splitlines() if x.startswith("interrupted")]
    assert lines == [f"interrupted: the round in progress is lost; {out / LAST_CHECKPOINT} holds {saved} frames "
                     "(continue with --resume)"], outcome.output
    assert [r["frames"] for r in read_metrics(out / "metrics.csv")] == [saved]


PARENTS = {signal.SIGINT, signal.SIGTERM}


def _report_signal_masks(report) -> None:
    """A worker's start (spawned by :func:`start_worker`): its masks before and after it
    leaves the signals to its parent."""
    own = os.getpid()
    report.put({field: signal_set(own, field) for field in ("SigBlk", "ShdPnd")})
    leave_signals_to_parent()
    report.put({field: signal_set(own, field) for field in ("SigBlk", "ShdPnd", "SigIgn")})


def test_a_signal_while_a_worker_starts_waits_and_is_then_dropped() -> None:
    """Ctrl-C in a pool's first seconds, while its workers still import torch: before, it
    killed them (the run then ended with a lost-worker error); now each is born with both
    signals blocked, holds them pending and drops them once it ignores them."""
    ctx = mp.get_context("spawn")
    report = ctx.Queue()
    proc = ctx.Process(target=_report_signal_masks, args=(report,), daemon=True)
    start_worker(proc)
    assert not PARENTS & set(signal.pthread_sigmask(signal.SIG_BLOCK, [])), "the parent's mask is restored"
    for sig in PARENTS:
        os.kill(proc.pid, sig)  # the child is still starting Python
    born, settled = report.get(timeout=PROCESS_START_S), report.get(timeout=PROCESS_START_S)
    proc.join(PROCESS_START_S)
    assert PARENTS <= born["SigBlk"] and PARENTS <= born["ShdPnd"], born  # blocked, and waiting
    assert PARENTS <= settled["SigIgn"] and not PARENTS & (settled["SigBlk"] | settled["ShdPnd"]), settled
    assert proc.exitcode == 0
