"""Learned segmenter speed: milliseconds per frame at the profile's resolution, one thread.

    python benchmarks/perception.py [--json] [--weights models/segmenter_cpu.pt] [--profile cpu]
                                    [--frames 300] [--seed 0]

Renders ``--frames`` views of a generated house (seed ``--seed``) at random navigable
poses at the profile's resolution (cpu: 160x120) and times
``LearnedSegmenter.predict`` on each (batch 1, as the agent calls it; BatchNorm folded at
load, the traced frozen graph the agent runs), after warm-up frames, with torch, BLAS and
OpenMP pinned to one thread. Each frame is also run eagerly (``graph=False``, the fallback
when tracing fails), alternating with the graph so both see the same load. Reports the
median and mean by wall clock and by this thread's CPU time (the machine is shared, so
the CPU figure is the steadier one) and the eager figures beside them. Goal (issue 10):
at most 8 ms per 160x120 frame.
Without a weights file the network of the default settings is timed with random
weights (speed does not depend on the values) and the output says so.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
DEFAULT_FRAMES = 300
WARMUP_FRAMES = 20
GOAL_MS = 8.0
MS = 1e3


def main() -> None:
    for name in THREAD_ENV_VARS:  # before numpy and torch load
        os.environ[name] = "1"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--weights", default="models/segmenter_cpu.pt", help="segmenter weights file")
    parser.add_argument("--profile", default="cpu", help="config profile (cpu: 160x120)")
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="frames to time")
    parser.add_argument("--seed", type=int, default=0, help="house and pose seed")
    args = parser.parse_args()

    import numpy as np
    import torch

    from objnav.train.config import load_config
    from objnav.eval.provenance import short_commit
    from objnav.perception.learned import LearnedSegmenter
    from objnav.perception.training import untrained_network
    from objnav.sim.house import generate_house
    from objnav.sim.navgrid import NavGrid
    from objnav.sim.render import Renderer
    from objnav.types import CameraIntrinsics, Observations

    torch.set_num_threads(1)
    cfg = load_config(args.profile)
    sim = cfg.sim
    if os.path.isfile(args.weights):
        segmenter, source = LearnedSegmenter.from_file(args.weights), args.weights
    else:
        net = untrained_network(cfg.perception.train)
        segmenter, source = LearnedSegmenter(net, sim.depth_max_m), "random weights (no weights file)"
    eager = LearnedSegmenter(segmenter.net, segmenter.depth_max_m, graph=False)
    scene = generate_house(args.seed)
    body = cfg.embodiment
    grid = NavGrid.from_scene(scene, body.agent_radius_m, body.agent_height_m, sim.nav_cell_m, body.obstacle_min_height_m)
    renderer = Renderer.from_config(scene, sim, seed=args.seed)
    intrinsics = CameraIntrinsics.from_hfov(sim.width, sim.height, sim.hfov_deg)
    rng = np.random.default_rng(args.seed)
    n = args.frames + WARMUP_FRAMES
    observations = []
    for (x, y), yaw in zip(grid.sample_navigable(rng, n), rng.uniform(-np.pi, np.pi, n)):
        f = renderer.render(float(x), float(y), float(yaw), body.camera_height_m, sim.camera_tilt_deg)
        observations.append(Observations(rgb=f.rgb, depth=f.depth, pose=np.zeros(3), goal=0, intrinsics=intrinsics,
                                         depth_range=(sim.depth_min_m, sim.depth_max_m)))
    times: dict[str, tuple[list[float], list[float]]] = {"graph": ([], []), "eager": ([], [])}
    for k, obs in enumerate(observations):
        for name, seg in (("graph", segmenter), ("eager", eager)):
            t0, c0 = time.perf_counter(), time.thread_time()
            seg.predict(obs)
            if k >= WARMUP_FRAMES:
                times[name][0].append((time.perf_counter() - t0) * MS)
                times[name][1].append((time.thread_time() - c0) * MS)
    (wall, cpu), (eager_wall, eager_cpu) = times["graph"], times["eager"]
    first = observations[0]
    traced = segmenter.graphs.uses_graph(torch.as_tensor(first.rgb)[None], torch.as_tensor(first.depth)[None])
    result = {
        "benchmark": "perception",
        "weights": source,
        "arch": segmenter.arch.as_dict(),
        "parameters": sum(p.numel() for p in segmenter.net.parameters()),
        "resolution": f"{sim.width}x{sim.height}",
        "frames": args.frames,
        "threads": torch.get_num_threads(),
        "wall_ms_median": round(statistics.median(wall), 3),
        "wall_ms_mean": round(statistics.fmean(wall), 3),
        "cpu_ms_median": round(statistics.median(cpu), 3),
        "cpu_ms_mean": round(statistics.fmean(cpu), 3),
        "graph": traced,
        "eager_wall_ms_median": round(statistics.median(eager_wall), 3),
        "eager_cpu_ms_median": round(statistics.median(eager_cpu), 3),
        "eager_cpu_ms_mean": round(statistics.fmean(eager_cpu), 3),
        "speedup_cpu_median": round(statistics.median(eager_cpu) / statistics.median(cpu), 3),
        "goal_ms": GOAL_MS,
        "meets_goal_cpu": statistics.median(cpu) <= GOAL_MS,
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "commit": short_commit(),
        "machine": platform.node(),
        "torch": torch.__version__,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"segmenter {source} ({result['parameters']} parameters) at {result['resolution']}, 1 thread, "
          f"{args.frames} frames")
    print(f"  wall  median {result['wall_ms_median']:.2f} ms  mean {result['wall_ms_mean']:.2f} ms")
    print(f"  CPU   median {result['cpu_ms_median']:.2f} ms  mean {result['cpu_ms_mean']:.2f} ms  "
          f"(goal <= {GOAL_MS} ms: {'met' if result['meets_goal_cpu'] else 'not met'})")
    print(f"  eager CPU median {result['eager_cpu_ms_median']:.2f} ms (graph {'used' if traced else 'NOT used'}: "
          f"{result['speedup_cpu_median']:.2f}x)")


if __name__ == "__main__":
    sys.exit(main())
