"""The time a process was stopped (SIGSTOP, Ctrl-Z): counted by the stop watch,
and left out of every running time: a training run's frames/s from the clock up to the
metrics log, a worker's units and episodes, a learner's updates, an evaluation's episodes."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from failure_helpers import eval_args, start_cli, train_args, val_root, wait_for
from objnav.clock import Span, StopWatch
from objnav.train.metrics_log import COLUMNS, LEGACY_COLUMNS, MetricsLog, read_metrics, summarize_training
from objnav.train.api import train
from train_helpers import HALF, TRAIN_SPLIT, VAL_SPLIT, drq_config, train_kwargs

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]  # the worker, learner and loop tests' houses

STOP_S = 6.0  # longer than the default gap (5 s) that tells a stop from a late wake

EVAL_STEPS = ["task.max_episode_steps=60"]  # episodes of well under a second, the stop in one of them
needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="stops processes by their pid")


def stop_the_group_once(proc: subprocess.Popen, ready, what: str) -> None:
    """Once ``ready()``, SIGSTOP to the command's whole group (workers too) for STOP_S, then SIGCONT."""
    wait_for(lambda: proc.poll() is not None or ready(), what)
    os.killpg(proc.pid, signal.SIGSTOP)
    time.sleep(STOP_S)
    os.killpg(proc.pid, signal.SIGCONT)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_gap_longer_than_the_limit_counts_less_its_tick() -> None:
    clock = FakeClock()
    watch = StopWatch(tick_s=0.5, gap_s=5.0, clock=clock)
    for now, seen in ((0.5, 0.0), (1.0, 0.0), (5.9, 0.0),  # 4.9 s: a late wake, not a stop
                      (15.9, 9.5), (16.4, 9.5)):  # 10 s: a stop of 9.5 s besides the tick slept
        clock.now = now
        watch.look()
        assert watch.stopped_s == seen, now
    clock.now = 26.4  # a stop the heartbeat has not looked at yet reads at once
    assert watch.stopped_s == 19.0
    watch.look()
    assert watch.stopped_s == 19.0
    with pytest.raises(ValueError, match="tick_s"):
        StopWatch(tick_s=5.0, gap_s=5.0)


def test_a_closed_watch_keeps_what_it_counted_and_does_not_start_again() -> None:
    clock = FakeClock()
    watch = StopWatch(tick_s=0.5, gap_s=5.0, clock=clock).start()
    clock.now = 10.0  # a stop the heartbeat has not looked at, counted by the close
    watch.close()
    assert watch.stopped_s == 9.5
    clock.now = 100.0  # long after: no longer watched, so not a stop
    assert watch.stopped_s == 9.5
    watch.close()  # a second close changes nothing
    assert watch.stopped_s == 9.5
    with pytest.raises(RuntimeError, match="closed"):
        watch.start()


def test_a_span_leaves_out_the_stops_within_it_and_never_goes_negative() -> None:
    clock = FakeClock()
    watch = StopWatch(tick_s=0.5, gap_s=5.0, clock=clock)
    clock.now = 20.0
    watch.look()  # a stop of 19.5 s before the span: not its own
    span = Span(watch)
    assert span.read()[1] == 0.0
    clock.now = 30.0  # 9.5 s stopped within it
    wall, stopped = span.read()
    assert stopped == min(9.5, wall)  # clamped to the span's own wall time, which is tiny here
    assert span.running_s() >= 0.0
    plain = Span()
    time.sleep(0.01)
    wall, stopped = plain.read()
    assert stopped == 0.0 and wall >= 0.01 and plain.running_s() >= wall  # read later, nothing stopped


WATCHED = """
import sys
from objnav.clock import StopWatch
with StopWatch(tick_s=0.05, gap_s=1.0) as watch:
    print("ready", flush=True)
    sys.stdin.readline()
    print(watch.stopped_s, flush=True)
"""


@needs_proc
def test_a_process_stopped_with_sigstop_reads_the_stop() -> None:
    proc = subprocess.Popen([sys.executable, "-c", WATCHED], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(1.5)
        os.kill(proc.pid, signal.SIGCONT)
        out, _ = proc.communicate("\n", timeout=30)
    finally:
        proc.kill()
    # 1.5 s less one tick; the upper bound leaves room for a late wake on a loaded machine
    assert 1.3 < float(out) < 2.5


def test_a_log_from_before_paused_s_reads_as_never_stopped_and_resumes_into_the_new_columns(tmp_path: Path) -> None:
    path = tmp_path / "metrics.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=LEGACY_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for i in (1, 2):
            writer.writerow({"frames": 100 * i, "updates": i, "wall_s": 4.0 * i})
    rows = read_metrics(path)
    assert [r["paused_s"] for r in rows] == [None, None] and [r["wall_s"] for r in rows] == [4.0, 8.0]
    assert summarize_training(rows).frames_per_s == 25.0
    MetricsLog(path.parent, resume_frames=100, tensorboard=False).append({"frames": 200, "wall_s": 9.0,
                                                                          "paused_s": 1.0})
    assert next(csv.reader(path.open())) == list(COLUMNS)
    rows = read_metrics(path)
    assert [(r["frames"], r["paused_s"]) for r in rows] == [(100, None), (200, 1.0)]
    t = summarize_training(rows)
    assert (t.wall_s, t.running_s, t.frames_per_s) == (9.0, 8.0, 25.0)


@needs_proc
def test_a_training_run_stopped_for_seconds_keeps_its_frames_per_s(tmp_path_factory, tmp_path: Path) -> None:
    """SIGSTOP to the whole group (trainer and workers) in a round, then SIGCONT: the round's
    row counts the stop in ``paused_s`` (within ``wall_s``), not in its frames/s."""
    root = val_root(tmp_path_factory)
    out = tmp_path / "run"
    proc = start_cli(train_args(root, out, "train.pool=process", "train.houses=2", frames=10_000, workers=2),
                     own_group=True)
    try:
        logged = out / "metrics.csv"
        stop_the_group_once(proc, lambda: logged.is_file() and len(read_metrics(logged)) >= 1, "a first round logged")
        os.killpg(proc.pid, signal.SIGTERM)  # stop after the round in progress, the stopped one
        proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    rows = read_metrics(out / "metrics.csv")
    assert rows[0]["paused_s"] == 0.0 and len(rows) >= 2, rows
    stopped = [r for r in rows if r["paused_s"] > 0]
    assert stopped, rows
    first = stopped[0]
    assert STOP_S - 1.0 < first["paused_s"] < STOP_S + 0.5, first  # the stop less a tick of 0.5 s
    before = rows[rows.index(first) - 1]
    assert first["wall_s"] - before["wall_s"] > first["paused_s"]
    round_s = first["wall_s"] - before["wall_s"] - (first["paused_s"] - before["paused_s"])
    assert first["frames_per_s"] == pytest.approx((first["frames"] - before["frames"]) / round_s, rel=1e-3)


@needs_proc
def test_an_evaluation_stopped_for_seconds_times_its_episodes_without_the_stop(tmp_path_factory,
                                                                               tmp_path: Path) -> None:
    """The episodes' seconds (what ``--status`` times the episodes left by) leave a stop out;
    the summary's, the command's wall time, keeps it. The stop lands in an episode but for
    the few milliseconds between two (a record written, the next one timed from before its
    reset), where the test would pass without the change."""
    root = val_root(tmp_path_factory)
    out = tmp_path / "eval"
    log = out / "episodes.jsonl"
    proc = start_cli(eval_args(root, out, "--workers", "1", episodes=4) + EVAL_STEPS, own_group=True)
    try:
        stop_the_group_once(proc, lambda: log.is_file() and log.read_text().count("\n") >= 1, "a first episode")
        proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0
    seconds = [json.loads(line)["seconds"] for line in log.read_text().splitlines()]
    assert len(seconds) == 20 and max(seconds) < STOP_S - 1.0, seconds
    assert json.loads((out / "summary.json").read_text())["seconds"] > STOP_S


WORKER_AND_LEARNER = """
import json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[2])
import torch
from train_helpers import TRAIN_SPLIT, drq_config
from objnav.clock import StopWatch
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import load_split
from objnav.train.api import make_learner, resolve_config
from objnav.train.episodes import StreamState, stream_episodes, stream_houses
from objnav.train.workers import RolloutWorker, WorkerSpec, WorkUnit

torch.set_num_threads(1)
root = Path(sys.argv[1])
cfg = resolve_config(drq_config(10_000), "drq")
channels = policy_channels(cfg.mapping)
houses = stream_houses([TRAIN_SPLIT.house_name(s) for s in TRAIN_SPLIT.house_seeds], 1)
spec = WorkerSpec(cfg, "drq", channels, root / "scenes", stream_episodes(load_split(root, TRAIN_SPLIT), houses))
learner = make_learner("drq", cfg, channels)
worker = RolloutWorker(spec)
unit = WorkUnit(0, StreamState.start(0, len(spec.stream_episodes[0]), 0), 1, learner.policy_state(), min_frames=400)
out = {}
print("collecting", flush=True)
start = time.perf_counter()
result = worker.run(unit)
out["unit_wall"], out["unit"] = time.perf_counter() - start, result.seconds
out["episodes"] = [ep.stats.seconds for ep in result.episodes]
learner.watch = StopWatch().start()
print("learning", flush=True)
start = time.perf_counter()
while time.perf_counter() - start < 2.0:
    learner.learn(result.episodes, 10**6)
out["learn_wall"], out["updates"] = time.perf_counter() - start, learner.update_seconds
worker.close()
print(json.dumps(out), flush=True)
"""


@needs_proc
def test_a_workers_units_and_episodes_and_a_learners_updates_leave_a_stop_out(root: Path) -> None:
    """A worker's process (the worker watches itself) and a learner's (given a watch, as the
    training loop gives it its own: next test), each stopped 6 s in the middle of its work:
    the unit's, its episodes' and the updates' seconds stay well under the wall time, which
    holds the stop. The stop lands in an episode (loading the weights takes milliseconds)
    and in an update (about 40 a call, a push between calls)."""
    tests = str(Path(__file__).parent)
    proc = subprocess.Popen([sys.executable, "-c", WORKER_AND_LEARNER, str(root), tests],
                            stdout=subprocess.PIPE, text=True)
    try:
        for phase in ("collecting", "learning"):
            assert proc.stdout.readline().strip() == phase
            time.sleep(0.3)
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(STOP_S)
            os.kill(proc.pid, signal.SIGCONT)
        out, _ = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 0
    times = json.loads(out.strip().splitlines()[-1])
    assert times["unit_wall"] > STOP_S and times["learn_wall"] > STOP_S, times
    assert times["unit"] < times["unit_wall"] - (STOP_S - 1.0), times
    assert sum(times["episodes"]) <= times["unit"] + 0.05, times  # the episodes, stop or not, lie within the unit
    assert 0.0 < times["updates"] < times["learn_wall"] - (STOP_S - 1.0), times


def test_the_training_loop_hands_its_stop_watch_to_the_learner(root: Path, tmp_path: Path, monkeypatch) -> None:
    """What lets ``update_seconds`` leave out stops in a run: every round's updates see the
    one watch of the loop's run."""
    from objnav.train.drq_trainer import DrqLearner

    seen: list = []
    original = DrqLearner.learn

    def learn(self, episodes, decisions_before):
        seen.append(self.watch)
        return original(self, episodes, decisions_before)

    monkeypatch.setattr(DrqLearner, "learn", learn)
    train("drq", drq_config(HALF, "train.eval_every_frames=0"), tmp_path, plot=False, **train_kwargs(root))
    assert seen and all(isinstance(w, StopWatch) for w in seen) and len({id(w) for w in seen}) == 1, seen
