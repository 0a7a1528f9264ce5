"""Evaluation episodes/s and training frames/s on the local and the Ray backend, by workers.

Everything runs in one process on one local Ray (``ray.init(num_cpus=max workers)``), the
local backend's cases beside the Ray ones, on the default dataset's val houses (training
too: this measures speed, not learning; the val split is the small one to build):

- ``eval``: ``objnav.eval.evaluate`` of the ``random-goal`` agent (map, planner, a goal
  every 25 steps), ``--episodes-per-scene`` per house; episodes/s over the whole call
  (start-up included).
- ``train``: ``objnav.train.train`` of DrQ, ``--frames`` frames on two houses; frames/s
  over the rounds (the pool's start excluded, as the run's own figure).
- ``overhead``: per unit of work, what the backend adds to the work itself.
  Evaluation, one worker: the interval between two records at the driver minus the
  episode's own time in the worker (the first record, which carries the start-up, left
  out). Training, one round of every stream with new weights each round (what a training
  round sends): the round's wall time at the driver minus its slowest unit's own time.
  Each is shown as a share of the local backend's time per unit.
- ``paper``: one DrQ unit at the ``paper`` profile (640x480, 480-cell maps, 240 -> 208 DrQ
  input) in a Ray actor, with the profile's learned segmenter (random initial weights of
  its architecture where ``models/segmenter_paper.pt`` does not exist): peak memory of
  the worker, seconds per frame, bytes of acting weights and of one transition; then 16
  and 64 workers by arithmetic (BENCHMARKS.md).

Episodes are cut at ``--max-steps`` (default 100) so the run stays short; shorter units
make the overhead's share larger, not smaller. A case that fails still leaves the figures
of the cases before it printed (with ``error`` naming it), and the script exits non-zero.

    nice -n 10 python benchmarks/scaling.py [--json] [--workers 1,2] [--episodes-per-scene 2] [--frames 800]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import resource
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import torch

from objnav.eval.backend import LOCAL, Backend, BackendKind, ray_session
from objnav.eval.harness import evaluate
from objnav.eval.plan import select_episodes
from objnav.eval.provenance import short_commit
from objnav.eval.rollout import RegistryAgent, WorkerJob, run_job
from objnav.task.dataset import ensure_dataset, load_split, split_spec
from objnav.train.config import load_config

RAY = Backend(BackendKind.RAY)
AGENT = "random-goal"
TRAIN_HOUSES = 2
OVERHEAD_ROUNDS = 3
PAPER_PROBE_STEPS = 30
KIB = 1024
PAPER_WORKERS = (16, 64)
PAPER_EPISODE_STEPS = 500  # the paper's step limit: the longest unit of a round
WORKERS_PER_NODE = 16  # a 16-core node, one worker per core (README "Many machines")


def eval_case(backend: Backend, workers: int, per_scene: int, max_steps: int, root: Path) -> dict[str, Any]:
    cfg = load_config("cpu", None, [f"task.max_episode_steps={max_steps}"])
    with tempfile.TemporaryDirectory(prefix="scaling_eval_") as out:
        start = time.perf_counter()
        s = evaluate(AGENT, cfg, "val", per_scene, workers, out, root=root, progress=False, backend=backend)
        wall = time.perf_counter() - start
    return {"case": "eval", "backend": backend.kind.value, "workers": workers, "episodes": s.episodes,
            "seconds": wall, "episodes_per_s": s.episodes / wall,
            "episode_seconds_mean": s.episode_seconds / s.episodes}


def train_case(backend: Backend, workers: int, frames: int, max_steps: int, root: Path) -> dict[str, Any]:
    from objnav.train.api import train

    cfg = load_config("cpu", None, [f"train.workers={workers}", f"train.total_frames={frames}",
                                    f"train.houses={TRAIN_HOUSES}", "train.eval_every_frames=0",
                                    "train.checkpoint_every_frames=0", "train.pool=process",
                                    f"task.max_episode_steps={max_steps}"])
    with tempfile.TemporaryDirectory(prefix="scaling_train_") as out:
        s = train("drq", cfg, out, root=root, train_split="val", progress=False, tensorboard=False, plot=False,
                  notice=lambda m: None, backend=backend)
    return {"case": "train", "backend": backend.kind.value, "workers": workers, "frames": s.frames,
            "episodes": s.episodes, "decisions": s.decisions, "frames_per_s": s.train_frames_per_s,
            "collect_frames_per_s": s.frames / s.collect_seconds}


def eval_overhead(backend: Backend, per_scene: int, max_steps: int, root: Path) -> dict[str, Any]:
    """One worker: driver-side interval between records minus the episodes' own seconds."""
    cfg = load_config("cpu", None, [f"task.max_episode_steps={max_steps}"])
    plan = select_episodes(load_split(root, "val"), per_scene)
    job = WorkerJob(cfg, root, "val", [(e.scene_id, e.episode_id) for e in plan], cfg.seed, RegistryAgent(AGENT),
                    episodes=plan)
    arrivals, seconds = [], []
    with ExitStack() as cleanup:  # closes the Ray session and actors (ray_records leaves them to its caller)
        if backend.is_ray:
            from objnav.eval.ray_backend import ray_records

            records = ray_records([job], backend, cleanup)
        else:
            records = run_job(job)
        for record in records:
            arrivals.append(time.perf_counter())
            seconds.append(record["seconds"])
    intervals = [b - a for a, b in zip(arrivals, arrivals[1:])]
    extra = [i - s for i, s in zip(intervals, seconds[1:])]
    return {"backend": backend.kind.value, "units": len(extra), "unit_seconds": sum(intervals) / len(intervals),
            "overhead_seconds": sum(extra) / len(extra)}


def _train_spec(profile: str, workers: int, max_steps: int, root: Path, overrides: tuple[str, ...] = ()):
    from objnav.mapping.policy_maps import policy_channels
    from objnav.train.api import resolve_config
    from objnav.train.episodes import select_houses, stream_episodes, stream_houses
    from objnav.train.workers import WorkerSpec

    cfg = resolve_config(load_config(profile, None, [f"train.workers={workers}", f"train.houses={TRAIN_HOUSES}",
                                                     f"task.max_episode_steps={max_steps}", *overrides]), "drq")
    spec = split_spec("val")
    per_stream = stream_episodes(load_split(root, spec), stream_houses(select_houses(spec, cfg.train), workers))
    return WorkerSpec(cfg, "drq", policy_channels(cfg.mapping), root / "scenes", per_stream)


def _weights(spec: Any, seed: int) -> dict[str, Any]:
    from objnav.agents.drq import DrqAgent

    agent = DrqAgent(spec.cfg.drq, spec.in_channels, seed=seed)
    return {"encoder": agent.encoder.state_dict(), "actor": agent.actor.state_dict()}


def _rounds(pool: Any, spec: Any, rounds: int) -> list[tuple[float, float, int, list[Any]]]:
    """(round wall at the driver, slowest unit's own seconds, frames, results) of each round."""
    from objnav.train.episodes import StreamState
    from objnav.train.workers import WorkUnit

    streams = [StreamState.start(s, len(eps), 0) for s, eps in enumerate(spec.stream_episodes)]
    out = []
    for r in range(rounds):
        weights = _weights(spec, r)  # a new version every round, as after an update
        start = time.perf_counter()
        for st in streams:
            pool.submit(WorkUnit(st.stream, st, r + 1, weights, random_decisions=0))
        results = pool.gather()
        out.append((time.perf_counter() - start, max(res.seconds for res in results), sum(r.frames for r in results),
                    results))
        streams = [res.stream_state for res in results]
    return out


def train_overhead(backend: Backend, workers: int, max_steps: int, root: Path) -> dict[str, Any]:
    from objnav.train.workers import make_pool

    spec = _train_spec("cpu", workers, max_steps, root)
    pool = make_pool(spec, True, backend)
    try:
        _rounds(pool, spec, 1)  # warm-up: envs built, houses loaded
        rounds = _rounds(pool, spec, OVERHEAD_ROUNDS)
        rss = _actor_rss(pool) if backend.is_ray else None
    finally:
        pool.close()
    wall = sum(r[0] for r in rounds) / len(rounds)
    return {"backend": backend.kind.value, "workers": workers, "units": len(rounds), "unit_seconds": wall,
            "overhead_seconds": sum(r[0] - r[1] for r in rounds) / len(rounds),
            "collect_frames_per_s": sum(r[2] for r in rounds) / sum(r[0] for r in rounds),
            "weights_bytes": len(pickle.dumps(_weights(spec, 0))), "worker_peak_rss_mib": rss}


def _actor_rss(pool: Any) -> float:
    """Peak resident memory of the pool's first actor, MiB."""
    def peak(_self: Any) -> int:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    return pool.ray.get(pool.actors[0].__ray_call__.remote(peak)) / KIB


def paper_segmenter(folder: Path) -> tuple[tuple[str, ...], str]:
    """Overrides that give the ``paper`` profile's segmenter, and where its weights came from.

    Without the profile's weights file (it needs a 640x480 training run, a GPU's job), random
    initial weights of the architecture the profile trains stand in: right for memory and
    time per frame, not for behaviour (the probe's numbers are about cost only).
    """
    from objnav.perception.learned import save_weights
    from objnav.perception.records import TrainingRecord
    from objnav.perception.training import untrained_network

    cfg = load_config("paper")
    weights = cfg.perception.weights
    if cfg.perception.kind != "learned" or (weights and Path(weights).is_file()):
        return (), f"{cfg.perception.kind}: {weights}"
    torch.manual_seed(0)
    path = folder / "segmenter_paper_random_init.pt"
    save_weights(path, untrained_network(cfg.perception.train).eval(), cfg.sim.depth_max_m, TrainingRecord())
    return (f"perception.weights={path}",), f"learned: random initial weights ({weights} does not exist)"


def paper_probe(root: Path) -> dict[str, Any]:
    """One DrQ unit at the paper profile in a Ray actor: memory, time per frame, bytes."""
    from objnav.train.ray_pool import RayPool

    with tempfile.TemporaryDirectory(prefix="scaling_paper_") as folder:
        segmenter, source = paper_segmenter(Path(folder))
        spec = _train_spec("paper", 1, PAPER_PROBE_STEPS, root, ("train.houses=1", *segmenter))
        pool = RayPool(spec, 1, RAY)
        try:
            (_, own, frames, results), = _rounds(pool, spec, 1)
            rss = _actor_rss(pool)
        finally:
            pool.close()
    episode = results[0].episodes[0]
    return {"segmenter": source, "frames": frames, "seconds_per_frame": own / frames, "worker_peak_rss_mib": rss,
            "weights_bytes": len(pickle.dumps(_weights(spec, 0))), "transition_obs_bytes": int(episode.obs[0].nbytes),
            "obs_shape": list(episode.obs.shape[1:])}


def paper_estimate(probe: dict[str, Any], decisions_per_frame: float) -> list[dict[str, Any]]:
    """16 and 64 workers at the paper profile, from the probe (reasoning in BENCHMARKS.md).

    A round is one episode per stream (at most ``PAPER_EPISODE_STEPS`` frames); Ray keeps one
    copy of an object per node, so a round's weights cross the network once per node.
    """
    frames_per_worker = 1.0 / probe["seconds_per_frame"]
    round_s = PAPER_EPISODE_STEPS / frames_per_worker
    out = []
    for workers in PAPER_WORKERS:
        nodes = math.ceil(workers / WORKERS_PER_NODE)
        frames_s = workers * frames_per_worker
        transitions_s = frames_s * decisions_per_frame
        out.append({"workers": workers, "nodes": nodes, "memory_gib": workers * probe["worker_peak_rss_mib"] / KIB,
                    "weights_bytes_per_round": probe["weights_bytes"],
                    "weights_network_bytes_per_s": nodes * probe["weights_bytes"] / round_s,
                    "frames_per_s": frames_s, "transitions_per_s": transitions_s,
                    "transition_bytes_per_s": transitions_s * probe["transition_obs_bytes"],
                    "learner_updates_per_s_needed": transitions_s})  # DrQ: one update per transition
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workers", default="1,2", help="worker counts, comma separated")
    parser.add_argument("--episodes-per-scene", type=int, default=2)
    parser.add_argument("--frames", type=int, default=800)
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--root", type=Path, default=Path("data/objnav_v2"))
    parser.add_argument("--skip-paper", action="store_true", help="no paper-profile probe")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)  # as every worker and the learner (the inline case runs here)
    counts = [int(w) for w in args.workers.split(",")]
    ensure_dataset(args.root, "val", progress=not args.json)
    load = [os.getloadavg()[0]]
    import ray

    start = time.perf_counter()
    ray.init(num_cpus=max(counts), include_dashboard=False, log_to_driver=False)
    ray_start = time.perf_counter() - start
    out: dict[str, Any] = {"commit": short_commit(), "ray_version": ray.__version__, "ray_start_seconds": ray_start,
                           "max_steps": args.max_steps, "results": [], "overhead": {}}
    try:
        measure(args, counts, out)
    except BaseException as err:  # the figures measured so far still print, then the error stands
        out["error"] = f"{type(err).__name__}: {err}"
        raise
    finally:
        load.append(os.getloadavg()[0])
        out["load_before_after"] = load
        if args.json:
            print(json.dumps(out, indent=1))
        else:
            print(json.dumps({k: v for k, v in out.items() if k != "results"}, indent=1))


def measure(args: argparse.Namespace, counts: list[int], out: dict[str, Any]) -> None:
    """Every case into ``out``, in order, so a failing case leaves the earlier ones there."""
    with ray_session(RAY):
        for backend in (LOCAL, RAY):
            for w in counts:
                out["results"].append(eval_case(backend, w, args.episodes_per_scene, args.max_steps, args.root))
                out["results"].append(train_case(backend, w, args.frames, args.max_steps, args.root))
                _report(out["results"][-2:], args.json)
        ev = {b.kind.value: eval_overhead(b, args.episodes_per_scene, args.max_steps, args.root) for b in (LOCAL, RAY)}
        tr = {b.kind.value: train_overhead(b, max(counts), args.max_steps, args.root) for b in (LOCAL, RAY)}
        for name, case in (("eval", ev), ("train", tr)):
            case["ray_overhead_share_of_local_unit"] = case["ray"]["overhead_seconds"] / case["local"]["unit_seconds"]
            out["overhead"][name] = case
        if not args.skip_paper:
            out["paper_probe"] = probe = paper_probe(args.root)
            rate = [r for r in out["results"] if r["case"] == "train" and r["backend"] == "local"][-1]
            out["paper_estimate"] = paper_estimate(probe, rate["decisions"] / rate["frames"])


def _report(rows: list[dict[str, Any]], quiet: bool) -> None:
    if quiet:
        return
    for r in rows:
        rate = f"{r['episodes_per_s']:.2f} episodes/s" if r["case"] == "eval" else f"{r['frames_per_s']:.1f} frames/s"
        print(f"{r['case']:>5} {r['backend']:>5} x{r['workers']}: {rate}", flush=True)


if __name__ == "__main__":
    main()
