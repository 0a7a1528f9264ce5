"""Training frames/s at a profile (default ``cpu``) for DrQ and SemExp's PPO, 1 and 2 workers.

Each case is a short real training run (``objnav.train.train``) on the default dataset's
train houses, periodic evaluation and checkpoints off, into a temporary folder. Printed per
case: frames/s over the run's rounds (the figure that sets ``train.total_frames``),
frames/s of the collection alone (time waiting for the workers), ms per learner update,
decisions per 1000 frames, and the 1-minute load average before and after (the VM is
shared: other jobs slow every figure down).

    python benchmarks/train_speed.py [--frames 8000] [--profile cpu] [--cases drq:2,drq:1,semexp:2,semexp:1]

A short run measures the start of training (an untrained policy); later rates move with
what the policy does (early STOPs shorten episodes, unreachable goals add decisions).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from objnav.eval.provenance import short_commit
from objnav.train.config import load_config
from objnav.train.api import train

DEFAULT_CASES = "drq:2,drq:1,semexp:2,semexp:1"
DEFAULT_FRAMES = 8000
SECONDS_PER_HOUR = 3600.0


def measure(kind: str, workers: int, frames: int, profile: str, root: Path) -> dict:
    cfg = load_config(profile, None, [f"train.workers={workers}", f"train.total_frames={frames}",
                                      "train.eval_every_frames=0", "train.checkpoint_every_frames=0"])
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="train_speed_") as out:
        start = time.perf_counter()
        s = train(kind, cfg, out, root=root, progress=False, tensorboard=False, plot=False, notice=lambda m: None)
        total = time.perf_counter() - start
    rounds_s = s["frames"] / s["train_frames_per_s"]
    return {
        "agent": kind, "workers": workers, "frames": s["frames"], "episodes": s["episodes"],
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
    parser.add_argument("--cases", default=DEFAULT_CASES, help="agent:workers, comma separated")
    parser.add_argument("--root", type=Path, default=Path("data/objnav_v2"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = []
    for case in args.cases.split(","):
        kind, workers = case.split(":")
        results.append(measure(kind, int(workers), args.frames, args.profile, args.root))
        if not args.json:
            r = results[-1]
            print(f"{r['agent']:>6} x{r['workers']}: {r['frames_per_s']:.1f} frames/s ({r['collect_frames_per_s']:.1f} "
                  f"collecting), {r['ms_per_update']:.0f} ms/update ({100 * r['update_share']:.0f}% of the rounds), "
                  f"{r['decisions_per_1000_frames']:.0f} decisions/1000 frames, {r['episodes']} episodes, "
                  f"{r['frames']} frames; 2 h = {r['frames_in_2h'] / 1e3:.0f}k frames; load "
                  f"{r['load_before']:.1f} -> {r['load_after']:.1f}", flush=True)
    if args.json:
        print(json.dumps({"commit": short_commit(), "profile": args.profile, "results": results}, indent=1))
    else:
        print(f"commit {short_commit()}, profile {args.profile}")


if __name__ == "__main__":
    main()
