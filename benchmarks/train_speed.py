"""Training frames/s at a profile (default ``cpu``) for DrQ and SemExp's PPO, 1 and 2 workers.

Each case is a short real training run (``objnav.train.train``) on the default dataset's
train houses, periodic evaluation and checkpoints off, into a temporary folder. Printed per
case: frames/s over the run's rounds (the figure that sets ``train.total_frames``),
frames/s of the collection alone (time waiting for the workers), ms per learner update,
decisions per 1000 frames, and the 1-minute load average before and after (the VM is
shared: other jobs slow every figure down).

    python benchmarks/train_speed.py [--frames 8000] [--profile cpu] [--cases drq:2,drq:1,semexp:2,semexp:1,drq:10/2]
        [--set drq.seed_decisions=50] [--compare /tmp/objnav_old/src --repeats 3 --set-new drq.actor_lag_rounds=1]

A case ``agent:streams/processes`` shares the streams among fewer worker processes
(``train.processes``); for ``--compare`` give such settings with ``--set-new`` (an older
commit lacks them).

``--compare SRC`` measures each case alternately with this checkout's code and with the
package under ``SRC`` (another commit's ``src``, e.g. from ``git worktree add``), each in a
fresh process, in the order new, old, old, new, ... so that the load of a shared machine
falls on both alike, and prints the ratio of frames/s per pair and their geometric mean.

A short run measures the start of training (an untrained policy); later rates move with
what the policy does (early STOPs shorten episodes, unreachable goals add decisions).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from objnav.eval.provenance import short_commit
from objnav.train.api import train

try:
    from objnav.train.config import load_config
except ImportError:  # commits before the run config moved to objnav.train.config (7b5d973)
    from objnav.config import load_config

DEFAULT_CASES = "drq:2,drq:1,semexp:2,semexp:1"
DEFAULT_FRAMES = 8000
DEFAULT_REPEATS = 3
SECONDS_PER_HOUR = 3600.0


def parse_case(case: str) -> tuple[str, int, int | None]:
    """``agent:streams`` or ``agent:streams/processes`` -> (agent, streams, processes or None)."""
    kind, _, shape = case.partition(":")
    streams, _, processes = shape.partition("/")
    return kind, int(streams), int(processes) if processes else None


def _fields(result: object) -> dict:
    """A ``train()`` result's figures by name: a ``TrainResult`` here, a dict from commits
    before it (``--compare`` runs an older ``src`` through this same function)."""
    return result if isinstance(result, dict) else result.as_dict()  # type: ignore[attr-defined]


def measure(kind: str, workers: int, frames: int, profile: str, root: Path, overrides: list[str],
            processes: int | None = None) -> dict:
    shape = [f"train.workers={workers}"] + ([] if processes is None else [f"train.processes={processes}"])
    cfg = load_config(profile, None, [*shape, f"train.total_frames={frames}",
                                      "train.eval_every_frames=0", "train.checkpoint_every_frames=0", *overrides])
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="train_speed_") as out:
        start = time.perf_counter()
        s = _fields(train(kind, cfg, out, root=root, progress=False, tensorboard=False, plot=False,
                          notice=lambda m: None))
        total = time.perf_counter() - start
    rounds_s = s["frames"] / s["train_frames_per_s"]
    return {
        "agent": kind, "workers": cfg.train.workers,
        "processes": getattr(cfg.train, "processes", 0) or cfg.train.workers,  # older commits: one per stream
        "frames": s["frames"], "episodes": s["episodes"],
        "decisions": s["decisions"], "updates": s["updates"],
        "frames_per_s": s["train_frames_per_s"], "collect_frames_per_s": s["frames"] / s["collect_seconds"],
        "ms_per_update": 1e3 * s["update_seconds"] / max(s["updates"], 1),
        "update_share": s["update_seconds"] / rounds_s,
        "decisions_per_1000_frames": 1e3 * s["decisions"] / s["frames"],
        "frames_in_2h": s["train_frames_per_s"] * 2 * SECONDS_PER_HOUR,
        "seconds_with_setup": total, "load_before": load_before, "load_after": os.getloadavg()[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES)
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--cases", default=DEFAULT_CASES,
                        help="agent:streams or agent:streams/processes (train.processes), comma separated")
    parser.add_argument("--root", type=Path, default=Path("data/objnav_v2"))
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)")
    parser.add_argument("--compare", type=Path, metavar="SRC", help="another commit's src folder to compare with")
    parser.add_argument("--set-new", action="append", default=[], metavar="KEY=VALUE",
                        help="with --compare: an override for this checkout's runs only (a setting SRC lacks)")
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS, help="pairs per case with --compare")
    args = parser.parse_args()
    if args.compare is not None:
        compare(args)
        return
    results = []
    for case in args.cases.split(","):
        kind, workers, processes = parse_case(case)
        results.append(measure(kind, workers, args.frames, args.profile, args.root, args.set, processes))
        if not args.json:
            r = results[-1]
            print(f"{r['agent']:>6} x{r['workers']}/{r['processes']}: {r['frames_per_s']:.1f} frames/s "
                  f"({r['collect_frames_per_s']:.1f} collecting), {r['ms_per_update']:.0f} ms/update ({100 * r['update_share']:.0f}% of the rounds), "
                  f"{r['decisions_per_1000_frames']:.0f} decisions/1000 frames, {r['episodes']} episodes, "
                  f"{r['frames']} frames; 2 h = {r['frames_in_2h'] / 1e3:.0f}k frames; load "
                  f"{r['load_before']:.1f} -> {r['load_after']:.1f}", flush=True)
    if args.json:
        print(json.dumps({"commit": short_commit(), "profile": args.profile, "results": results}, indent=1))
    else:
        print(f"commit {short_commit()}, profile {args.profile}")


def _run_case(src: Path, case: str, args: argparse.Namespace, extra: list[str]) -> dict:
    """One case in a fresh process with ``src`` first on the path; its result dict."""
    command = [sys.executable, __file__, "--json", "--cases", case, "--frames", str(args.frames),
               "--profile", args.profile, "--root", str(args.root.resolve())]
    for override in args.set + extra:
        command += ["--set", override]
    env = {**os.environ, "PYTHONPATH": str(src.resolve())}
    out = subprocess.run(command, env=env, check=True, capture_output=True, text=True).stdout
    data = json.loads(out[out.index("{"):])
    return {**data["results"][0], "commit": data["commit"]}


def compare(args: argparse.Namespace) -> None:
    """Each case alternately with this checkout and ``args.compare`` (new, old, old, new, ...)."""
    new_src = Path(__file__).resolve().parents[1] / "src"
    for case in args.cases.split(","):
        ratios = []
        for repeat in range(args.repeats):
            order = [("new", new_src, args.set_new), ("old", args.compare, [])]
            runs = {}
            for label, src, extra in order if repeat % 2 == 0 else order[::-1]:
                runs[label] = _run_case(src, case, args, extra)
                r = runs[label]
                print(f"{case} {label} ({r['commit']}, {r['workers']} streams on {r['processes']} processes): "
                      f"{r['frames_per_s']:.1f} frames/s "
                      f"({r['collect_frames_per_s']:.1f} collecting), {r['ms_per_update']:.0f} ms/update, "
                      f"{r['updates']} updates, {r['frames']} frames, load {r['load_before']:.1f} -> "
                      f"{r['load_after']:.1f}", flush=True)
            ratios.append(runs["new"]["frames_per_s"] / runs["old"]["frames_per_s"])
            print(f"{case} pair {repeat + 1}: new / old = {ratios[-1]:.2f}", flush=True)
        mean = math.exp(sum(math.log(r) for r in ratios) / len(ratios))
        print(f"{case}: new / old frames/s = {mean:.2f} (geometric mean of {len(ratios)} pairs: "
              f"{', '.join(f'{r:.2f}' for r in ratios)})", flush=True)


if __name__ == "__main__":
    main()
