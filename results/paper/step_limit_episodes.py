"""What DrQ does in the episodes it loses to the step limit and frontier wins (issue 11's evidence).

Table I's DrQ row runs out of steps in 105 of the 1000 val episodes, frontier in 57; 37 of
DrQ's are episodes frontier wins (``failure_analysis.md``). This replays those 37 with the
committed DrQ policy (``models/drq_cpu.pt``, Table I's checkpoint) and with frontier, each
episode seeded as the evaluation seeded it, checks that every replay reproduces its logged
steps, success and path length, and writes ``step_limit_episodes.md`` beside this file:
per agent, decisions, steps per decision, how the planner spent the steps (driving to the
goal, the fallbacks of an unreachable goal, waiting at a reached goal) and where the agent
went. Analysis of results only: nothing here is tuned. Run from the checkout's root
(about 10 minutes on 2 cores, the two agents in parallel):

    python results/paper/step_limit_episodes.py
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DRQ = ROOT / "results/paper/evals/drq-240159f"
FRONTIER = ROOT / "results/baselines/frontier"
CHECKPOINT = ROOT / "models/drq_cpu.pt"
DATASET = ROOT / "data/objnav_v2"
# Planner reasons, grouped: driving towards the chosen goal, falling back because the goal
# is unreachable, standing at a reached goal until the next decision.
TOWARDS_GOAL = {"goal", "full_map", "clear_collisions", "dilation", "target_reached"}
FALLBACK = {"frontier", "frontier_dilation", "nothing_left"}
WAITING = {"goal_reached"}
VISIT_CELL_M = 0.5  # trajectory cells for "distinct places visited"


def load(folder: Path) -> dict[str, dict]:
    return {r["episode_id"]: r for r in map(json.loads, (folder / "episodes.jsonl").read_text().splitlines())}


def chosen() -> list[str]:
    """DrQ's step-limit failures that frontier wins, in plan order."""
    drq, frontier = load(DRQ), load(FRONTIER)
    return sorted(i for i, r in drq.items() if r["steps"] >= 500 and not r["success"] and frontier[i]["success"])


class Steps:
    """Per step: the planner's reason and the action."""

    def __init__(self) -> None:
        self.reasons: list[str] = []
        self.actions: list[int] = []

    def start(self, env, obs, info, agent) -> None:
        pass

    def step(self, obs, reward, terminated, truncated, info, agent, action) -> None:
        plan = getattr(agent, "_last_plan", None)
        self.reasons.append("none" if plan is None else plan.reason.value)
        self.actions.append(int(action))


def replay(agent_name: str, ids: list[str]) -> list[dict]:
    """Run the episodes as the evaluation ran them; one row of behaviour per episode."""
    import torch

    torch.set_num_threads(1)
    from objnav.agents.episode import run_episode
    from objnav.agents.registry import make_agent
    from objnav.eval.plan import episode_seed, select_episodes
    from objnav.eval.rollout import seed_everything
    from objnav.task.dataset import SCENES_DIR, ensure_dataset, load_split
    from objnav.task.env import ObjectNavEnv
    from objnav.train.config import load_config
    from objnav.types import Action

    cfg = load_config("cpu")
    ensure_dataset(DATASET, "val", progress=False)
    plan = {ep.episode_id: ep for ep in select_episodes(load_split(DATASET, "val"), None)}
    episodes = [plan[i] for i in ids]
    env = ObjectNavEnv(episodes, DATASET / SCENES_DIR, sim_cfg=cfg.sim, task_cfg=cfg.task, body=cfg.embodiment,
                       robot_cfg=cfg.robot)
    kwargs = {"checkpoint": str(CHECKPOINT)} if agent_name == "drq" else {}
    rows = []
    for index, ep in enumerate(episodes):
        seed = episode_seed(0, ep)
        seed_everything(seed)
        agent = make_agent(agent_name, cfg, seed, **kwargs)
        steps = Steps()
        info = run_episode(env, agent, cfg.mapping, options={"episode_index": index}, seed=seed, observer=steps)
        cells = {(int(x // (VISIT_CELL_M / cfg.mapping.cell_m)), int(y // (VISIT_CELL_M / cfg.mapping.cell_m)))
                 for x, y in agent.trajectory}
        n = len(steps.reasons)
        rows.append({
            "episode_id": ep.episode_id, "steps": int(info["steps"]), "success": bool(info["success"]),
            "path_length": float(info["path_length"]), "decisions": int(agent.decisions),
            "towards_goal": sum(r in TOWARDS_GOAL for r in steps.reasons) / n,
            "fallback": sum(r in FALLBACK for r in steps.reasons) / n,
            "waiting": sum(r in WAITING for r in steps.reasons) / n,
            "turning": sum(a in (Action.TURN_LEFT, Action.TURN_RIGHT) for a in steps.actions) / n,
            "places": len(cells), "collisions": int(info["collisions"]),
        })
    env.close()
    return rows


def check(rows: list[dict], log: dict[str, dict], name: str) -> None:
    """Every replay must be the evaluated episode: same steps, success and path length."""
    for r in rows:
        want = log[r["episode_id"]]
        same = (r["steps"] == want["steps"] and r["success"] == want["success"]
                and abs(r["path_length"] - want["path_length"]) < 1e-6)
        if not same:
            sys.exit(f"{name} {r['episode_id']}: replay differs from the log ({r} vs {want})")


def main() -> None:
    ids = chosen()
    with ProcessPoolExecutor(max_workers=2) as pool:
        drq_rows, frontier_rows = pool.map(replay, ["drq", "frontier"], [ids, ids])
    check(drq_rows, load(DRQ), "drq")
    check(frontier_rows, load(FRONTIER), "frontier")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    mean = statistics.mean
    out = [f"# DrQ's step-limit failures that frontier wins ({len(ids)} val episodes)", "",
           f"Regenerated by `python results/paper/step_limit_episodes.py` at commit {commit}: each episode "
           "replayed with `models/drq_cpu.pt` (Table I's DrQ) and with frontier, seeded as the evaluations "
           "seeded it; every replay reproduces its logged steps, success and path length. Shares are of each "
           "agent's steps; places: distinct 0.5 m cells of the trajectory.", "",
           "| Agent | steps | decisions | steps per decision | towards the goal | fallback (goal unreachable) "
           "| waiting at a reached goal | turning actions | path length (m) | places | collisions |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, rows in (("DrQ (ours)", drq_rows), ("Nearest frontier", frontier_rows)):
        steps = sum(r["steps"] for r in rows)
        decisions = sum(r["decisions"] for r in rows)
        out.append(f"| {name} | {mean(r['steps'] for r in rows):.0f} | {decisions / len(rows):.1f} | "
                   f"{steps / decisions:.1f} | {mean(r['towards_goal'] for r in rows):.2f} | "
                   f"{mean(r['fallback'] for r in rows):.2f} | {mean(r['waiting'] for r in rows):.2f} | "
                   f"{mean(r['turning'] for r in rows):.2f} | {mean(r['path_length'] for r in rows):.1f} | "
                   f"{mean(r['places'] for r in rows):.0f} | {mean(r['collisions'] for r in rows):.1f} |")
    out += ["", "Per episode (DrQ; frontier's steps beside it):", "",
            "| episode | DrQ decisions | steps per decision | fallback share | places | frontier steps |",
            "|---|---:|---:|---:|---:|---:|"]
    for d, f in zip(drq_rows, frontier_rows):
        out.append(f"| {d['episode_id']} | {d['decisions']} | {d['steps'] / d['decisions']:.1f} | "
                   f"{d['fallback']:.2f} | {d['places']} | {f['steps']} |")
    (HERE / "step_limit_episodes.md").write_text("\n".join(out) + "\n")
    print("\n".join(out[:8]))


if __name__ == "__main__":
    main()
