"""Where a training frame's milliseconds go: one short real run, timers in every process.

Runs ``objnav.train.train`` (default: DrQ, ``cpu`` profile, 2 worker processes, periodic
evaluation and checkpoints off) with wall-clock timers wrapped round the stages:

- main process (the learner): building the weights to send, waiting for the workers
  (``gather``), pushing episodes into the replay, the updates;
- every worker process: waiting for a work unit, loading weights, building the agent,
  env reset, the env step (render, move, geodesic reward), the modular agent's stages
  (perception, mapping, policy, planning), the episode's end (final record, explored
  area), and the result's pickling (timed separately: a second ``pickle.dumps`` of the
  result, the queue pickles it again in its feeder thread).

Printed: ms per frame per stage (wall time; a worker's stages add up to its busy time,
the learner's to the rounds), with ``--cprofile`` also each process's top functions by own
time (cProfile slows Python-heavy code down: use it for *where*, the timers for *how much*).

    python benchmarks/train_profile.py [--agent drq] [--frames 6000] [--workers 2] [--cprofile]
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import io
import json
import os
import pickle
import pstats
import signal
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import objnav.train.workers as workers_mod
from objnav.eval.provenance import short_commit

if TYPE_CHECKING:  # the package is imported in main(), after the timers are set
    from objnav.train.api import TrainResult

TOP_FUNCTIONS = 25


class Timers:
    """Seconds and calls per name; ``wrap(owner, attr, name)`` times a function in place."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.counts: dict[str, float] = defaultdict(float)

    def wrap(self, owner: Any, attr: str, name: str) -> None:
        original = getattr(owner, attr)

        @functools.wraps(original)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start
                self.calls[name] += 1

        setattr(owner, attr, timed)

    def as_dict(self) -> dict[str, Any]:
        return {"seconds": dict(self.seconds), "calls": dict(self.calls), "counts": dict(self.counts)}


def _install_worker_timers(timers: Timers) -> None:
    """Wrap the worker-side stages (classes patched in this process only)."""
    import objnav.agents.learned as learned
    import objnav.agents.registry as registry
    import objnav.mapping.mapper as mapper
    import objnav.perception.learned as learned_seg
    import objnav.perception.segmenter as segmenter
    import objnav.planning.evidence as evidence
    import objnav.planning.targets as targets
    import objnav.planning.planner as planner
    import objnav.sim.render as render
    import objnav.task.env as env
    import objnav.task.goals as goals
    import objnav.train.rollout as rollout
    from objnav.agents import adapters, modular

    timers.wrap(workers_mod.RolloutWorker, "run", "worker: run (busy)")
    for cls in (learned.DrqGoalPolicy, learned.SemExpGoalPolicy):
        timers.wrap(cls, "load_policy_state", "weights: load")
        timers.wrap(cls, "decide", "agent: policy decide")
        timers.wrap(cls, "final_record", "episode end: final record")
    timers.wrap(registry, "modular_agent", "episode: build agent")
    timers.wrap(env.ObjectNavEnv, "reset", "env: reset (incl. house load)")
    timers.wrap(env.ObjectNavEnv, "step", "env: step (all)")
    timers.wrap(render.Renderer, "render", "env: render")
    timers.wrap(goals.GoalRegion, "distance", "env: geodesic distance")
    timers.wrap(env.ObjectNavEnv, "_act", "env: move")
    timers.wrap(modular.ModularAgent, "act", "agent: act (all)")
    timers.wrap(modular.ModularAgent, "_decide", "agent: decide (all)")
    timers.wrap(modular.ModularAgent, "_plan", "agent: plan (all)")
    timers.wrap(mapper.SemanticMapper, "update", "agent: mapper update")
    timers.wrap(planner.FMMPlanner, "plan", "agent: FMM planner")
    timers.wrap(targets.TargetTracker, "update", "agent: target tracker")
    timers.wrap(evidence.EvidenceTracker, "update", "agent: target tracker")
    timers.wrap(segmenter.GroundTruthSegmenter, "predict", "agent: segmenter")
    timers.wrap(learned_seg.LearnedSegmenter, "predict", "agent: segmenter")
    timers.wrap(modular, "policy_input", "agent: policy input")
    timers.wrap(adapters.ObservationAdapter, "__call__", "agent: observation adapter")
    timers.wrap(rollout, "explored_area_m2", "episode: explored area")
    timers.wrap(rollout, "run_training_episode", "episode: whole")


def profiled_worker_main(tasks: Any, results: Any) -> None:
    """``_worker_main`` with timers (and cProfile); writes its numbers to ``OBJNAV_PROFILE_DIR``."""
    out = Path(os.environ["OBJNAV_PROFILE_DIR"])
    timers = Timers()
    _install_worker_timers(timers)
    profiler = cProfile.Profile() if os.environ.get("OBJNAV_CPROFILE") else None

    class TimedTasks:
        def get(self) -> Any:
            start = time.perf_counter()
            message = tasks.get()
            timers.seconds["worker: wait for work unit"] += time.perf_counter() - start
            return message

    class TimedResults:
        def put(self, message: Any) -> None:
            start = time.perf_counter()
            payload = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
            timers.seconds["ipc: pickle result (extra copy)"] += time.perf_counter() - start
            timers.counts["ipc: result bytes"] += len(payload)
            results.put(message)

    # The pool terminates a worker whose unit is past the budget: its numbers are written still.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    start = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    try:
        ORIGINAL_WORKER_MAIN(TimedTasks(), TimedResults())
    finally:
        if profiler is not None:
            profiler.disable()
        timers.seconds["worker: lifetime"] += time.perf_counter() - start
        pid = os.getpid()
        (out / f"worker_{pid}.json").write_text(json.dumps(timers.as_dict()))
        if profiler is not None:
            profiler.dump_stats(str(out / f"worker_{pid}.prof"))


ORIGINAL_WORKER_MAIN: Callable[..., None] = workers_mod._worker_main


def _install_main_timers(timers: Timers) -> None:
    import objnav.agents.drq as drq
    import objnav.train.drq_trainer as drq_trainer
    import objnav.train.loop as loop
    import objnav.train.ppo_trainer as ppo_trainer

    timers.wrap(loop.TrainingLoop, "run_round", "learner: round (all)")
    for pool in (workers_mod.LocalProcessPool, workers_mod.InlinePool):
        timers.wrap(pool, "gather", "learner: wait for workers")
        if hasattr(pool, "finished"):  # commits with the barrier-free schedule
            timers.wrap(pool, "finished", "learner: wait for workers")
    timers.wrap(workers_mod.LocalProcessPool, "submit", "learner: submit units")
    for cls in (drq_trainer.DrqLearner, ppo_trainer.PpoLearner):
        timers.wrap(cls, "policy_state", "learner: weights to send")
    if hasattr(loop.TrainingLoop, "_snapshot"):  # commits with objnav.train.schedule
        timers.wrap(loop.TrainingLoop, "_snapshot", "learner: weights snapshot (incl. weights to send)")
        timers.wrap(cls, "learn", "learner: learn (all)")
    timers.wrap(drq_trainer.DrqLearner, "push", "learner: replay push")
    timers.wrap(drq.DrqAgent, "update", "learner: DrQ update")


def _top_functions(paths: list[Path], title: str) -> str:
    if not paths:
        return ""
    stream = io.StringIO()
    stats = pstats.Stats(str(paths[0]), stream=stream)
    for path in paths[1:]:
        stats.add(str(path))
    stream.write(f"\n=== {title}: top {TOP_FUNCTIONS} by own time ===\n")
    stats.sort_stats("tottime").print_stats(TOP_FUNCTIONS)
    return stream.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agent", default="drq")
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--root", type=Path, default=Path("data/objnav_v2"))
    parser.add_argument("--cprofile", action="store_true", help="also cProfile every process")
    parser.add_argument("--json", type=Path, help="write the raw numbers here")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override (repeatable), e.g. drq.seed_decisions=50 to profile updates early")
    args = parser.parse_args()

    from objnav.train.api import train

    try:
        from objnav.train.config import load_config
    except ImportError:  # commits before the run config moved to objnav.train.config (7b5d973)
        from objnav.config import load_config

    with tempfile.TemporaryDirectory(prefix="train_profile_") as tmp:
        prof_dir = Path(tmp) / "profile"
        prof_dir.mkdir()
        os.environ["OBJNAV_PROFILE_DIR"] = str(prof_dir)
        if args.cprofile:
            os.environ["OBJNAV_CPROFILE"] = "1"
        workers_mod._worker_main = profiled_worker_main
        main_timers = Timers()
        _install_main_timers(main_timers)
        cfg = load_config(args.profile, None, [f"train.workers={args.workers}", f"train.total_frames={args.frames}",
                                               "train.eval_every_frames=0", "train.checkpoint_every_frames=0",
                                               *args.set])
        profiler = cProfile.Profile() if args.cprofile else None
        load_before = os.getloadavg()[0]
        if profiler is not None:
            profiler.enable()
        summary = train(args.agent, cfg, Path(tmp) / "run", root=args.root, progress=False, tensorboard=False,
                        plot=False, notice=lambda m: None)
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(str(prof_dir / "main.prof"))
        load_after = os.getloadavg()[0]
        worker_numbers = [json.loads(p.read_text()) for p in sorted(prof_dir.glob("worker_*.json"))]
        report = _report(summary, main_timers.as_dict(), worker_numbers, args)
        print(report)
        print(f"commit {short_commit()}, load {load_before:.1f} -> {load_after:.1f}")
        if args.cprofile:
            print(_top_functions([prof_dir / "main.prof"], "learner process"))
            print(_top_functions(sorted(prof_dir.glob("worker_*.prof")), "worker processes (summed)"))
        if args.json:
            args.json.write_text(json.dumps({"summary": summary.as_dict(), "main": main_timers.as_dict(),
                                             "workers": worker_numbers}, indent=1))


def _report(summary: TrainResult, main: dict[str, Any], workers: list[dict[str, Any]], args: Any) -> str:
    frames = summary.frames
    lines = [f"{args.agent} x{args.workers}, {frames} frames, {summary.episodes} episodes, "
             f"{summary.decisions} decisions, {summary.updates} updates, {summary.rounds} rounds; "
             f"{summary.train_frames_per_s:.1f} frames/s over the rounds",
             "", "| process | stage | calls | ms total / frame | ms per call |", "|---|---|---:|---:|---:|"]
    for name in sorted(main["seconds"]):
        s, n = main["seconds"][name], main["calls"].get(name, 0)
        lines.append(f"| learner | {name} | {n} | {1e3 * s / frames:.2f} | {1e3 * s / max(n, 1):.2f} |")
    merged: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    for w in workers:
        for name, s in w["seconds"].items():
            merged[name] += s
        for name, n in w["calls"].items():
            calls[name] += n
    for name in sorted(merged):
        s = merged[name]
        lines.append(f"| workers (sum of {len(workers)}) | {name} | {calls.get(name, 0)} | {1e3 * s / frames:.2f} | "
                     f"{1e3 * s / max(calls.get(name, 0), 1):.2f} |")
    result_bytes = sum(w["counts"].get("ipc: result bytes", 0) for w in workers)
    lines.append(f"\nresult bytes sent: {result_bytes / 1e6:.1f} MB ({result_bytes / frames:.0f} bytes/frame)")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
