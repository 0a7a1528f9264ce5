"""Whole-agent speed in one process: env (sim) + perception + mapping + policy + planning.

    python benchmarks/agent_speed.py [--json] [--agent NAME] [--checkpoint PATH] [--episodes N]
                                     [--profile cpu] [--set section.key=value ...]
                                     [--compare-perception] [--march-sizes]

Runs ``NAME`` (default: frontier; any name of ``objnav.agents.registry``) on N episodes of
the default dataset's val split (built by ``ensure_dataset`` if missing), spread evenly
over its 1000 episodes, at the profile's resolution (cpu: 160x120), one thread, full
episodes (STOP or the step limit). A learned agent (``drq``, ``semexp``) needs
``--checkpoint`` (e.g. ``models/drq_cpu.pt``): its planner works harder than frontier's,
since its long-term goals lie anywhere in the local window. Reports steps/s by wall clock and by this process's
CPU time (the CI VM is shared, so the CPU figure is the steadier one), the time per step
of each stage in CPU time ("other": the loop, the observation adapter), and the episodes'
success as a sanity check (not a result). A segmenter's one-off start (the learned one traces
and freezes its graph on its first frame, 0.2-1.4 s by machine) is timed apart as
``startup_cpu_s``, on the first episode's first frame before its steps are timed: it is paid
once per process, not per step, and spread over a few hundred steps it would read as 0.3-2
ms a step. ``--compare-perception`` runs the agent with ``perception.kind`` gt and learned
on the same episodes, alternating episode by episode (both see the same load), and reports learned / gt steps/s; goal (issue 10): at least 80
steps/s with learned perception. ``--march-sizes`` also times every fast march
(``skfmm.distance``, wrapped for the run; nothing in objnav changes) and splits the marches
and their CPU time by the size of the field marched: windows round agent and goal, or the
whole map when a goal is not reachable inside its window.
"""

from __future__ import annotations

import argparse
import contextlib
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
PERCEPTION_PAIR = ("gt", "learned")
GOAL_LEARNED_STEPS_PER_S = 80.0  # issue 10: whole agent with learned perception, one process
MS = 1e3
# Field sizes (cells) the --march-sizes split is cut at; the last bin holds whole-map marches.
MARCH_BINS = (0, 10_000, 40_000, 100_000, 200_000, float("inf"))


def single_thread() -> None:
    """One BLAS/OpenMP/torch thread (SPEC: env workers run single-threaded); before numpy loads."""
    for name in THREAD_ENV_VARS:
        os.environ[name] = "1"


def episode_indices(count: int) -> list[int]:
    """``count`` indices spread evenly over the val split (every house, every category)."""
    count = max(1, min(count, VAL_EPISODES))
    return [(i * VAL_EPISODES) // count + (i * 7) % (VAL_EPISODES // count) for i in range(count)]


class AgentRun:
    """One agent in its own env, accumulating steps, times and results over episodes."""

    def __init__(self, agent_name: str, profile: str, overrides: list[str], checkpoint: str | None = None) -> None:
        from objnav.agents.adapters import ObservationAdapter
        from objnav.agents.registry import make_agent
        from objnav.train.config import load_config
        from objnav.task.env import ObjectNavEnv

        self.agent_name, self.profile, self.overrides = agent_name, profile, list(overrides)
        self.cfg = cfg = load_config(profile, overrides=self.overrides)
        self.env = ObjectNavEnv(split="val", sim_cfg=cfg.sim, task_cfg=cfg.task, body=cfg.embodiment)
        self.checkpoint = checkpoint
        self.agent = make_agent(agent_name, cfg, cfg.seed, **({"checkpoint": checkpoint} if checkpoint else {}))
        self.adapt = ObservationAdapter.from_env(self.env)
        self.timings = getattr(self.agent, "timings", None)
        if self.timings is not None:
            self.agent.clock = time.process_time  # stage split in CPU time: the VM is shared
        self.totals = {k: 0.0 for k in STAGES}
        self.steps = self.episodes = 0
        self.successes = self.spl = self.wall = self.cpu = 0.0
        self.startup_cpu = 0.0

    def start(self, obs: Any) -> None:
        """The segmenter's first frame, untimed by the steps: its graph is built once a process.

        ``predict`` keeps no state between frames (a graph cache only), so the episode that
        follows takes the same steps as without this call.
        """
        segmenter = getattr(self.agent, "segmenter", None)
        if segmenter is not None:
            c0 = time.process_time()
            segmenter.predict(self.adapt(obs))
            self.startup_cpu = time.process_time() - c0

    def episode(self, index: int) -> None:
        from objnav.agents.adapters import episode_info

        env, agent, timings = self.env, self.agent, self.timings
        obs, _ = env.reset(options={"episode_index": index})
        agent.reset(episode_info(env, self.cfg.mapping, privileged=agent.needs_privileged))  # ground truth: not timed
        if self.episodes == 0:
            self.start(obs)
        before = dict(timings) if timings is not None else {}
        w0, c0 = time.perf_counter(), time.process_time()
        done, info = False, {}
        while not done:
            action = agent.act(self.adapt(obs))
            t = time.process_time()
            obs, _, terminated, truncated, info = env.step(int(action))
            self.totals["sim"] += time.process_time() - t
            done = terminated or truncated
            self.steps += 1
        self.wall += time.perf_counter() - w0
        self.cpu += time.process_time() - c0
        if timings is not None:
            for key in STAGES[1:]:
                self.totals[key] += timings.get(key, 0.0) - before.get(key, 0.0)
        self.successes += float(info["success"])
        self.spl += float(info["spl"])
        self.episodes += 1

    def result(self) -> dict[str, Any]:
        cfg, steps = self.cfg, self.steps
        per_step = {k: self.totals[k] / steps * MS for k in STAGES}
        per_step["other"] = self.cpu / steps * MS - sum(per_step.values())
        return {
            "agent": self.agent_name,
            "checkpoint": self.checkpoint,
            "profile": self.profile,
            "overrides": self.overrides,
            "perception": cfg.perception.kind,
            "resolution": f"{cfg.sim.width}x{cfg.sim.height}",
            "episodes": self.episodes,
            "steps": steps,
            "steps_per_s_wall": steps / self.wall,
            "steps_per_s_cpu": steps / self.cpu,
            "ms_per_step": per_step,
            "startup_cpu_s": self.startup_cpu,
            "success": self.successes / self.episodes,
            "spl": self.spl / self.episodes,
            "threads": 1,
            "commit": short_commit(),
            "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
        }


def run(agent_name: str, episodes: int, profile: str, overrides: list[str] | None = None,
        checkpoint: str | None = None) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    runner = AgentRun(agent_name, profile, list(overrides or []), checkpoint)
    for index in episode_indices(episodes):
        runner.episode(index)
    return runner.result()


def compare_perception(agent_name: str, episodes: int, profile: str, overrides: list[str] | None = None,
                       checkpoint: str | None = None) -> dict[str, Any]:
    """The agent with ground-truth and with learned perception on the same episodes.

    The two alternate episode by episode, so both see the same load on a shared machine;
    the ratio learned / gt of steps/s is the figure, with the absolute learned rate.
    """
    import torch

    torch.set_num_threads(1)
    runs = {kind: AgentRun(agent_name, profile, list(overrides or []) + [f"perception.kind={kind}"], checkpoint)
            for kind in PERCEPTION_PAIR}
    for index in episode_indices(episodes):
        for runner in runs.values():
            runner.episode(index)
    results = {kind: runner.result() for kind, runner in runs.items()}
    gt, learned = results["gt"], results["learned"]
    return {
        "benchmark": "agent_speed --compare-perception",
        **results,
        "ratio_cpu": learned["steps_per_s_cpu"] / gt["steps_per_s_cpu"],
        "ratio_wall": learned["steps_per_s_wall"] / gt["steps_per_s_wall"],
        "goal_steps_per_s": GOAL_LEARNED_STEPS_PER_S,
        "meets_goal_cpu": learned["steps_per_s_cpu"] >= GOAL_LEARNED_STEPS_PER_S,
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


class MarchTimer:
    """Wraps ``skfmm.distance`` as the planner calls it, recording (cells, CPU seconds) per march."""

    def __init__(self) -> None:
        import objnav.planning.fmm as fmm

        self.module, self.original = fmm.skfmm, fmm.skfmm.distance
        self.marches: list[tuple[int, float]] = []

    def __enter__(self) -> "MarchTimer":
        def timed(phi: Any, *args: Any, **kwargs: Any) -> Any:
            start = time.process_time()
            out = self.original(phi, *args, **kwargs)
            self.marches.append((int(phi.size), time.process_time() - start))
            return out

        self.module.distance = timed
        return self

    def __exit__(self, *exc: object) -> None:
        self.module.distance = self.original

    def split(self) -> list[dict[str, Any]]:
        """Marches, their CPU seconds and mean size per bin of MARCH_BINS."""
        total = sum(t for _, t in self.marches) or 1.0
        rows = []
        for lo, hi in zip(MARCH_BINS, MARCH_BINS[1:]):
            inside = [(n, t) for n, t in self.marches if lo <= n < hi]
            seconds = sum(t for _, t in inside)
            rows.append({"cells_from": lo, "cells_to": None if hi == float("inf") else hi,
                         "marches": len(inside), "cpu_s": seconds, "share_of_march_time": seconds / total,
                         "mean_cells": sum(n for n, _ in inside) / len(inside) if inside else 0.0,
                         "ms_per_march": MS * seconds / len(inside) if inside else 0.0})
        return rows


def print_marches(rows: list[dict[str, Any]]) -> None:
    print("fast marches by field size: cells | marches | CPU s | share | mean cells | ms each")
    for r in rows:
        to = "up" if r["cells_to"] is None else f"{r['cells_to']:.0f}"
        print(f"  {r['cells_from']:.0f}-{to} | {r['marches']} | {r['cpu_s']:.2f} | {r['share_of_march_time']:.0%} "
              f"| {r['mean_cells']:.0f} | {r['ms_per_march']:.1f}")


def print_table(r: dict[str, Any]) -> None:
    sets = f" {' '.join(r['overrides'])}" if r["overrides"] else ""
    ckpt = f" {r['checkpoint']}" if r.get("checkpoint") else ""
    print(f"agent {r['agent']}{ckpt} ({r['profile']}{sets}, {r['resolution']}), {r['episodes']} val episodes, "
          f"{r['steps']} steps, commit {r['commit']}, {r['machine']}")
    print(f"  steps/s: {r['steps_per_s_wall']:.1f} (wall)  {r['steps_per_s_cpu']:.1f} (CPU time)")
    split = "  ".join(f"{k} {v:.2f}" for k, v in r["ms_per_step"].items())
    print(f"  ms/step: {split}")
    print(f"  start-up (segmenter's first frame, once a process): {r['startup_cpu_s']:.2f} s CPU")
    print(f"  sanity: success {r['success']:.2f}  SPL {r['spl']:.2f}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--agent", default=DEFAULT_AGENT, help="agent name (objnav.agents.registry)")
    parser.add_argument("--checkpoint", default=None, metavar="PATH",
                        help="checkpoint of a learned agent (drq, semexp), e.g. models/drq_cpu.pt")
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help="val episodes to run")
    parser.add_argument("--profile", default="cpu", help="config profile (cpu: 160x120)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override, e.g. planner.fmm_order=1 (repeatable)")
    parser.add_argument("--compare-perception", action="store_true",
                        help="run with perception.kind gt and learned, alternating episodes; report the ratio")
    parser.add_argument("--march-sizes", action="store_true",
                        help="also split the fast marches' CPU time by the size of the field marched")
    args = parser.parse_args(argv)
    single_thread()
    from objnav.agents.registry import LAZY_FACTORIES

    if args.agent in LAZY_FACTORIES and not args.checkpoint:
        parser.error(f"--agent {args.agent} needs --checkpoint PATH (e.g. models/drq_cpu.pt for drq)")
    timer = MarchTimer() if args.march_sizes else None
    with timer or contextlib.nullcontext():
        if args.compare_perception:
            result = compare_perception(args.agent, args.episodes, args.profile, args.set, args.checkpoint)
        else:
            result = run(args.agent, args.episodes, args.profile, args.set, args.checkpoint)
    if timer is not None:
        result["marches"] = timer.split()
    if args.json:
        print(json.dumps(result, indent=2))
    elif args.compare_perception:
        for kind in PERCEPTION_PAIR:
            print_table(result[kind])
        print(f"learned / gt steps/s: {result['ratio_cpu']:.2f} (CPU time)  {result['ratio_wall']:.2f} (wall); "
              f"learned {result['learned']['steps_per_s_cpu']:.1f} steps/s CPU against the goal of "
              f"{GOAL_LEARNED_STEPS_PER_S:.0f}: {'met' if result['meets_goal_cpu'] else 'not met'}")
    else:
        print_table(result)
    if timer is not None and not args.json:
        print_marches(result["marches"])
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
