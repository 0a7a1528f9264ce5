"""How long an evaluation's workers wait at its end: fixed shares against shared shares.

Two parts, both printed (``--json``: as one JSON object, nothing else):

- ``replay``: every committed 1000-episode evaluation log under ``results/`` (its per-episode
  ``seconds``, in plan order), scheduled again on W workers two ways: fixed contiguous shares
  (each worker runs its own share, as ``objnav eval`` did before work sharing) and shared
  shares (:func:`objnav.eval.plan.take_next`: an idle worker takes the back half of the largest
  share left). The figure is the make-span, the busiest worker's sum of episode seconds; house
  loading and the logs' own contention are not modelled.
- ``measured``: the same small plan (``--episodes-per-scene`` per val house, ``--agent``) run on
  2 spawned workers both ways, interleaved, in this one process: wall clock from the start to
  the last record, and whether the records are the same.

    .venv/bin/python benchmarks/eval_schedule.py [--json] [--episodes-per-scene 4] [--agent frontier] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Sequence

from objnav.eval.local_pool import spawned_records
from objnav.eval.plan import episode_key, select_episodes, share_bounds, split_for_workers, take_next
from objnav.eval.provenance import short_commit
from objnav.eval.results import EPISODES_FILE, record_key
from objnav.eval.rollout import RegistryAgent, WorkerJob
from objnav.task.dataset import DEFAULT_ROOT, ensure_dataset, load_split
from objnav.train.config import load_config

REPO = Path(__file__).resolve().parents[1]
FULL_PLAN = 1000  # the val evaluations of the README's tables
REPLAY_WORKERS = (2, 4, 8)
VOLATILE = ("seconds",)


def fixed_makespan(seconds: Sequence[float], workers: int) -> float:
    return max(sum(seconds[i] for i in share) for share in split_for_workers(list(range(len(seconds))), workers))


def shared_makespan(seconds: Sequence[float], workers: int) -> float:
    """Event replay: the worker that frees first takes its next position from the board."""
    bounds = share_bounds(split_for_workers(list(range(len(seconds))), workers))
    clock = [0.0] * workers
    active = set(range(workers))
    while active:
        w = min(active, key=lambda v: (clock[v], v))
        i = take_next(bounds, w)
        if i is None:
            active.discard(w)
        else:
            clock[w] += seconds[i]
    return max(clock)


def plan_ordered_seconds(log: Path) -> list[float] | None:
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    if len(records) != FULL_PLAN:
        return None
    records.sort(key=record_key)  # the plan: houses sorted, then (numbered) file order
    return [float(r["seconds"]) for r in records]


def replay(results: Path) -> list[dict[str, Any]]:
    rows = []
    for log in sorted(results.glob(f"**/{EPISODES_FILE}")):
        seconds = plan_ordered_seconds(log)
        if seconds is None or sum(seconds) < 60.0:
            continue  # a partial plan, or the no-map random agent (seconds in all)
        row: dict[str, Any] = {"log": str(log.parent.relative_to(results)), "episode_hours": sum(seconds) / 3600}
        for w in REPLAY_WORKERS:
            row[f"fixed_{w}"] = fixed_makespan(seconds, w) / 60
            row[f"shared_{w}"] = shared_makespan(seconds, w) / 60
        rows.append(row)
    return rows


def measured(agent: str, per_scene: int, repeats: int, root: Path) -> list[dict[str, Any]]:
    cfg = load_config("cpu")
    ensure_dataset(root, "val", progress=False)
    plan = select_episodes(load_split(root, "val"), per_scene)
    keys = [episode_key(ep) for ep in plan]
    shares = split_for_workers(list(range(len(plan))), 2)
    factory = RegistryAgent(agent)
    own = [WorkerJob(cfg, root, "val", [keys[i] for i in share], cfg.seed, factory, worker_id=w)
           for w, share in enumerate(shares)]
    every = [WorkerJob(cfg, root, "val", keys, cfg.seed, factory, worker_id=w) for w in range(len(shares))]
    rows, records_of = [], {}
    for rep in range(repeats):
        for case, jobs, bounds in (("fixed", own, None), ("shared", every, share_bounds(shares))):
            start = time.perf_counter()
            records = list(spawned_records(jobs, Path(__file__), bounds))  # the path only names errors
            wall = time.perf_counter() - start
            got = {record_key(r): {k: v for k, v in r.items() if k not in VOLATILE} for r in records}
            records_of.setdefault(case, got)
            rows.append({"case": case, "repeat": rep, "episodes": len(records), "wall_s": wall,
                         "episode_s": sum(r["seconds"] for r in records)})
    same = records_of["fixed"] == records_of["shared"]
    for row in rows:
        row["same_records"] = same
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--agent", default="frontier")
    parser.add_argument("--episodes-per-scene", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--root", type=Path, default=REPO / DEFAULT_ROOT)
    parser.add_argument("--no-measure", action="store_true", help="only the replay of the committed logs")
    args = parser.parse_args()
    out: dict[str, Any] = {"commit": short_commit(), "replay": replay(REPO / "results")}
    if not args.no_measure:
        out["measured"] = measured(args.agent, args.episodes_per_scene, args.repeats, args.root)
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"replay of the committed 1000-episode logs (make-span in minutes), commit {out['commit']}")
    print(f"{'log':42s} {'ep. h':>6s}" + "".join(f" {'fixed ' + str(w):>9s} {'shared ' + str(w):>9s}"
                                               for w in REPLAY_WORKERS))
    for row in out["replay"]:
        print(f"{row['log']:42s} {row['episode_hours']:6.2f}" + "".join(
            f" {row[f'fixed_{w}']:9.1f} {row[f'shared_{w}']:9.1f}" for w in REPLAY_WORKERS))
    if "measured" in out:
        print(f"\nmeasured: {args.agent}, {args.episodes_per_scene} episodes per val house, 2 spawned workers")
        for row in out["measured"]:
            print(f"  {row['case']:6s} repeat {row['repeat']}: {row['episodes']} episodes, wall {row['wall_s']:.1f} s, "
                  f"episode seconds {row['episode_s']:.1f}, same records: {row['same_records']}")

if __name__ == "__main__":
    main()
