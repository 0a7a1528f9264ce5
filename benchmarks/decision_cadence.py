"""Decisions per episode under each ``agent.decision_cadence``, on a few train episodes.

    python benchmarks/decision_cadence.py [--agent random-goal] [--checkpoint PATH]
                                          [--episodes 8] [--profile cpu] [--digest]
                                          [--set section.key=value ...]

Runs ``--agent`` (default random-goal: the policy DrQ's seed decisions and an untrained
actor resemble; ``drq`` with ``--checkpoint``) on N episodes spread over the default
dataset's train split (never val) under FIXED and EARLY, and prints per cadence the mean
decisions per episode, steps per decision, the share of steps spent at a reached goal
waiting for the next decision, and success (a sanity check, not a result). ``--digest``
prints a sha256 per episode of its actions and trajectory instead, for a bit-for-bit
comparison with another commit (without the setting: run under that commit's source).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from typing import Any

DEFAULT_EPISODES = 8
DEFAULT_AGENT = "random-goal"
CADENCES = ("fixed", "early")


def episode_indices(count: int) -> list[int]:
    """``count`` indices spread evenly over the train split."""
    from objnav.task.dataset import split_spec

    spec = split_spec("train")
    total = len(spec.house_seeds) * spec.episodes_per_house
    count = max(1, min(count, total))
    return [(i * total) // count for i in range(count)]


class StepLog:
    """Per step: the action, and whether the agent stood at a reached non-target goal."""

    def __init__(self) -> None:
        self.actions: list[int] = []
        self.waiting = 0

    def start(self, env: Any, obs: Any, info: Any, agent: Any) -> None:
        self.actions, self.waiting = [], 0

    def step(self, obs: Any, reward: float, terminated: bool, truncated: bool, info: Any, agent: Any,
             action: Any) -> None:
        from objnav.planning.planner import PlanReason

        self.actions.append(int(action))
        plan = getattr(agent, "_last_plan", None)
        self.waiting += int(plan is not None and plan.reason == PlanReason.GOAL_REACHED)


def run(agent_name: str, checkpoint: str | None, episodes: int, profile: str, cadence: str | None,
        overrides: list[str]) -> list[dict[str, Any]]:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from objnav.agents.episode import run_episode
    from objnav.agents.registry import make_agent
    from objnav.task.env import ObjectNavEnv
    from objnav.train.config import load_config

    extra = [] if cadence is None else [f"agent.decision_cadence={cadence}"]
    cfg = load_config(profile, overrides=[*overrides, *extra])
    env = ObjectNavEnv(split="train", sim_cfg=cfg.sim, task_cfg=cfg.task, body=cfg.embodiment)
    kwargs = {} if checkpoint is None else {"checkpoint": checkpoint}
    out = []
    for index in episode_indices(episodes):
        agent = make_agent(agent_name, cfg, cfg.seed + index, **kwargs)
        log = StepLog()
        info = run_episode(env, agent, agent.mapping_cfg, options={"episode_index": index}, seed=cfg.seed + index,
                           observer=log)
        trajectory = np.asarray(agent.trajectory, dtype=np.float64)
        digest = hashlib.sha256(np.asarray(log.actions, np.int64).tobytes() + trajectory.tobytes()).hexdigest()
        out.append({"index": index, "steps": len(log.actions), "decisions": agent.decisions, "waiting": log.waiting,
                    "success": float(info["success"]), "digest": digest[:16]})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agent", default=DEFAULT_AGENT)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--digest", action="store_true", help="per-episode digests under the config's own cadence")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.digest:
        for row in run(args.agent, args.checkpoint, args.episodes, args.profile, None, args.overrides):
            print(row["index"], row["steps"], row["decisions"], row["digest"])
        return 0
    report = {}
    for cadence in CADENCES:
        rows = run(args.agent, args.checkpoint, args.episodes, args.profile, cadence, args.overrides)
        steps, decisions = sum(r["steps"] for r in rows), sum(r["decisions"] for r in rows)
        report[cadence] = {"episodes": len(rows), "decisions_per_episode": decisions / len(rows),
                           "steps_per_decision": steps / decisions, "waiting_share": sum(r["waiting"] for r in rows) / steps,
                           "steps_per_episode": steps / len(rows), "success": sum(r["success"] for r in rows) / len(rows)}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for cadence, r in report.items():
            print(f"{cadence:6s} {r['episodes']} episodes: {r['decisions_per_episode']:.1f} decisions/episode, "
                  f"{r['steps_per_decision']:.1f} steps/decision, {r['steps_per_episode']:.0f} steps/episode, "
                  f"{100 * r['waiting_share']:.1f}% of steps waiting at a reached goal, success {r['success']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
