"""Whole-agent speed in one process: env (sim) + perception + mapping + policy + planning.

    python benchmarks/agent_speed.py [--json] [--agent NAME] [--episodes N] [--profile cpu]
                                     [--set section.key=value ...]

Runs ``NAME`` (default: frontier; any name of ``objnav.agents.registry``) on N episodes of
the default dataset's val split (built by ``ensure_dataset`` if missing), spread evenly
over its 1000 episodes, at the profile's resolution (cpu: 160x120), one thread, full
episodes (STOP or the step limit). Reports steps/s by wall clock and by this process's
CPU time (the CI VM is shared, so the CPU figure is the steadier one), the time per step
of each stage in CPU time ("other": the loop, the observation adapter), and the episodes'
success as a sanity check (not a result).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

from objnav.eval.provenance import short_commit

THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
VAL_EPISODES = 1000  # objnav.task.dataset: 5 val houses x 200
DEFAULT_EPISODES = 10
DEFAULT_AGENT = "frontier"
STAGES = ("sim", "perception", "mapping", "policy", "planning")
MS = 1e3


def single_thread() -> None:
    """One BLAS/OpenMP/torch thread (SPEC: env workers run single-threaded); before numpy loads."""
    for name in THREAD_ENV_VARS:
        os.environ[name] = "1"


def episode_indices(count: int) -> list[int]:
    """``count`` indices spread evenly over the val split (every house, every category)."""
    count = max(1, min(count, VAL_EPISODES))
    return [(i * VAL_EPISODES) // count + (i * 7) % (VAL_EPISODES // count) for i in range(count)]


def run(agent_name: str, episodes: int, profile: str, overrides: list[str] | None = None) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    from objnav.agents.adapters import ObservationAdapter, episode_info
    from objnav.agents.registry import make_agent
    from objnav.train.config import load_config
    from objnav.task.env import ObjectNavEnv

    cfg = load_config(profile, overrides=overrides)
    env = ObjectNavEnv(split="val", sim_cfg=cfg.sim, task_cfg=cfg.task, body=cfg.embodiment)
    agent = make_agent(agent_name, cfg, cfg.seed)
    adapt = ObservationAdapter.from_env(env)
    privileged = agent.needs_privileged
    timings = getattr(agent, "timings", None)
    if timings is not None:
        agent.clock = time.process_time  # stage split in CPU time: the VM is shared
    totals = {k: 0.0 for k in STAGES}
    steps, successes, spl = 0, 0.0, 0.0
    wall = cpu = 0.0
    for index in episode_indices(episodes):
        obs, _ = env.reset(options={"episode_index": index})
        agent.reset(episode_info(env, cfg.mapping, privileged=privileged))  # ground truth: not timed
        before = dict(timings) if timings is not None else {}
        w0, c0 = time.perf_counter(), time.process_time()
        done, info = False, {}
        while not done:
            action = agent.act(adapt(obs))
            t = time.process_time()
            obs, _, terminated, truncated, info = env.step(int(action))
            totals["sim"] += time.process_time() - t
            done = terminated or truncated
            steps += 1
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        if timings is not None:
            for key in STAGES[1:]:
                totals[key] += timings.get(key, 0.0) - before.get(key, 0.0)
        successes += float(info["success"])
        spl += float(info["spl"])
    n = len(episode_indices(episodes))
    per_step = {k: totals[k] / steps * MS for k in STAGES}
    per_step["other"] = cpu / steps * MS - sum(per_step.values())
    return {
        "agent": agent_name,
        "profile": profile,
        "overrides": list(overrides or []),
        "resolution": f"{cfg.sim.width}x{cfg.sim.height}",
        "episodes": n,
        "steps": steps,
        "steps_per_s_wall": steps / wall,
        "steps_per_s_cpu": steps / cpu,
        "ms_per_step": per_step,
        "success": successes / n,
        "spl": spl / n,
        "threads": 1,
        "commit": short_commit(),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
    }


def print_table(r: dict[str, Any]) -> None:
    sets = f" {' '.join(r['overrides'])}" if r["overrides"] else ""
    print(f"agent {r['agent']} ({r['profile']}{sets}, {r['resolution']}), {r['episodes']} val episodes, "
          f"{r['steps']} steps, commit {r['commit']}, {r['machine']}")
    print(f"  steps/s: {r['steps_per_s_wall']:.1f} (wall)  {r['steps_per_s_cpu']:.1f} (CPU time)")
    split = "  ".join(f"{k} {v:.2f}" for k, v in r["ms_per_step"].items())
    print(f"  ms/step: {split}")
    print(f"  sanity: success {r['success']:.2f}  SPL {r['spl']:.2f}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--agent", default=DEFAULT_AGENT, help="agent name (objnav.agents.registry)")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="val episodes to run")
    parser.add_argument("--profile", default="cpu", help="config profile (cpu: 160x120)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override, e.g. planner.fmm_order=1 (repeatable)")
    args = parser.parse_args(argv)
    single_thread()
    result = run(args.agent, args.episodes, args.profile, args.set)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(result)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
