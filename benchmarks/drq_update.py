"""DrQ learning-step cost at the `cpu` and `paper` profiles on 2 threads.

Measures, per profile:

- ms per update on 2 threads (median and min over reps): replay sample + ``DrqAgent.update``
  (critic with K = M = 2 views, actor, temperature, target update; batch 8);
- the same update's CPU time on one thread, which is what it costs whatever else runs on
  the (shared) machine;
- ms per ``act`` (one 240 x 240 map: pool, centre crop, actor);
- the replay memory at capacity, computed from the buffer's layout;
- the training frames/s the learner alone would allow:

    frames/s (learner bound) = frames per decision / (updates per decision x s per update)

with 25 frames per decision (one long-term goal every 25 steps). It excludes simulation,
mapping and planning time, so it is a ceiling, not a training speed.

    python benchmarks/drq_update.py [--json] [--channels N] [--cpu-reps N] [--paper-reps N] [--only cpu]
        [--device cuda]

With ``--device cuda`` the networks and batches live on the GPU and each timed call ends
with ``torch.cuda.synchronize()``; the one-thread figure is then the host thread's CPU time
per update (kernel launches and the Python around them), not the update's compute.

The profiles' ``drq`` blocks come from ``load_config`` once the top-level Config has a
``drq`` section; until then from :data:`PROFILE_DRQ` (the same blocks as the YAML).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import torch

from objnav.eval.provenance import short_commit
from objnav.agents.drq import DrqAgent
from objnav.agents.drq_config import DrqConfig
from objnav.agents.replay import ReplayBuffer
from objnav.config import from_dict
from objnav.devices import check_device_name, device_unavailable
from objnav.train.config import load_config

THREADS = 2
FRAMES_PER_DECISION = 25
MAP_CELLS = 240  # the mapper's local window
LOCATION_CHANNELS = 2  # current and past locations (SPEC section 3)
PROFILE_DRQ: dict[str, dict] = {
    "cpu": {"input_size": 60, "crop_size": 52, "first_stride": 2, "shift_pad": 1},
    "paper": {},
}
MAP_DENSITY = 0.2  # fraction of lit cells in the synthetic maps


def profile_drq(profile: str) -> tuple[DrqConfig, int]:
    """The profile's DrqConfig and the policy input's channel count."""
    cfg = load_config(profile)
    drq = cfg.drq if hasattr(cfg, "drq") else from_dict(DrqConfig, PROFILE_DRQ[profile], source="PROFILE_DRQ")
    channels = 2 + cfg.mapping.num_categories + LOCATION_CHANNELS + int(drq.goal_map_channel)
    return drq, channels


def _filled_replay(drq: DrqConfig, channels: int, transitions: int) -> ReplayBuffer:
    shape = (channels, drq.input_size, drq.input_size)
    buf = ReplayBuffer(max(transitions, drq.batch_size), shape, verbose=False)
    g = torch.Generator().manual_seed(0)
    maps = lambda: (torch.rand(shape, generator=g) < MAP_DENSITY).float()  # noqa: E731
    buf.start_episode(maps(), 0)
    for t in range(transitions):
        buf.add(torch.rand(2, generator=g) * 2 - 1, 0.1, maps(), 0, terminal=t % 20 == 19)
        if t % 20 == 19:
            buf.start_episode(maps(), 0)
    return buf


def _synchronize(device: torch.device) -> None:
    """Wait for the device's queued kernels, so that a wall-clock time covers them."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def measure(profile: str, channels: int | None, reps: int, warmup: int, device: str = "cpu") -> dict:
    drq, default_channels = profile_drq(profile)
    channels = channels or default_channels
    agent = DrqAgent(drq, channels, device=device)
    dev = agent.device
    buf = _filled_replay(drq, channels, 4 * drq.batch_size)
    for _ in range(warmup):
        agent.update(buf.sample(drq.batch_size))
    _synchronize(dev)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        agent.update(buf.sample(drq.batch_size))
        _synchronize(dev)
        times.append(time.perf_counter() - t0)
    update_s, update_min_s = statistics.median(times), min(times)
    # One thread, CPU time of this thread: the compute cost, robust to other jobs' load.
    torch.set_num_threads(1)
    cpu_times = []
    for _ in range(max(1, reps // 2)):
        t0 = time.thread_time()
        agent.update(buf.sample(drq.batch_size))
        _synchronize(dev)
        cpu_times.append(time.thread_time() - t0)
    torch.set_num_threads(THREADS)
    t0 = time.perf_counter()
    for _ in range(reps):
        buf.sample(drq.batch_size)
    sample_s = (time.perf_counter() - t0) / reps
    obs = (torch.rand(1, channels, MAP_CELLS, MAP_CELLS) < MAP_DENSITY).float()
    agent.act(obs, torch.zeros(1, dtype=torch.long), sample=True)
    _synchronize(dev)
    t0 = time.perf_counter()
    for _ in range(reps):
        agent.act(obs, torch.zeros(1, dtype=torch.long), sample=True)
    _synchronize(dev)
    act_s = (time.perf_counter() - t0) / reps
    shape = (channels, drq.input_size, drq.input_size)
    replay_bytes = ReplayBuffer.estimate_nbytes(
        drq.replay_capacity, shape, fractional_channels=drq.replay_fractional_channels,
        extra_frames=drq.replay_extra_frames,
    )
    params = sum(p.numel() for m in (agent.encoder, agent.critic, agent.actor) for p in m.parameters())
    return {
        "profile": profile,
        "device": str(dev),
        "channels": channels,
        "input_size": drq.input_size,
        "crop_size": drq.crop_size,
        "first_stride": drq.first_stride,
        "conv_features": agent.encoder.out_dim,
        "parameters": params,
        "reps": reps,
        "ms_per_update": 1e3 * update_s,  # median over reps
        "ms_per_update_min": 1e3 * update_min_s,  # least disturbed by other load
        "cpu_ms_per_update_1thread": 1e3 * statistics.median(cpu_times),
        "ms_replay_sample": 1e3 * sample_s,
        "ms_per_act": 1e3 * act_s,
        "replay_capacity": drq.replay_capacity,
        "replay_gb_at_capacity": replay_bytes / 1e9,
        "replay_kb_per_transition": replay_bytes / drq.replay_capacity / 1e3,
        "learner_bound_frames_per_s": FRAMES_PER_DECISION / (drq.updates_per_decision * update_s),
        "learner_bound_frames_per_s_1thread_cpu": FRAMES_PER_DECISION
        / (drq.updates_per_decision * statistics.median(cpu_times)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--channels", type=int, default=None, help="policy-input channels (default: from config)")
    parser.add_argument("--cpu-reps", type=int, default=20)
    parser.add_argument("--paper-reps", type=int, default=2, help="the paper's encoder costs seconds per update")
    parser.add_argument("--only", choices=tuple(PROFILE_DRQ), default=None, help="measure one profile")
    parser.add_argument("--device", default="cpu", help="the learner's torch device: cpu or cuda")
    args = parser.parse_args()
    check_device_name("--device", args.device)
    if (why := device_unavailable(args.device)) is not None:
        parser.error(f"--device {args.device}: {why}")
    torch.set_num_threads(THREADS)
    runs = {"cpu": (args.cpu_reps, 3), "paper": (args.paper_reps, 1)}
    results = [
        measure(name, args.channels, reps, warmup, args.device)
        for name, (reps, warmup) in runs.items()
        if args.only in (None, name)
    ]
    meta = {"load_average_1min": os.getloadavg()[0], "commit": short_commit(), "torch": torch.__version__, "threads": THREADS, "machine": platform.processor()
            or platform.machine(), "frames_per_decision": FRAMES_PER_DECISION, "device": args.device,
            "gpu": torch.cuda.get_device_name() if args.device.startswith("cuda") else None}
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
        return
    print(f"DrQ update, batch 8, K = M = 2, {THREADS} threads, device {args.device}"
          + (f" ({meta['gpu']})" if meta["gpu"] else "")
          + f", torch {meta['torch']}, commit {meta['commit']}, load average {meta['load_average_1min']:.1f}")
    for r in results:
        print(
            f"{r['profile']:>5}: {r['channels']} x {r['input_size']} -> crop {r['crop_size']}, stride "
            f"{r['first_stride']}, {r['conv_features']} conv features, {r['parameters'] / 1e6:.1f} M params | "
            f"{r['ms_per_update']:.1f} ms/update (median of {r['reps']}, min {r['ms_per_update_min']:.1f}; 1-thread CPU {r['cpu_ms_per_update_1thread']:.1f}; replay sample {r['ms_replay_sample']:.1f} ms), "
            f"act {r['ms_per_act']:.1f} ms | replay {r['replay_gb_at_capacity']:.3f} GB at {r['replay_capacity']} "
            f"({r['replay_kb_per_transition']:.1f} kB/transition) | learner bound "
            f"{r['learner_bound_frames_per_s']:.1f} frames/s (2 threads, median), "
            f"{r['learner_bound_frames_per_s_1thread_cpu']:.1f} (1-thread CPU time)"
        )


if __name__ == "__main__":
    main()
