"""Local-planner speed: ms per ``FMMPlanner.plan`` call on a 480x480 map, typical and worst.

    python benchmarks/planning.py [--json] [--episodes N] [--steps S]

Typical: a point robot explores a grid house (rooms, doorways, furniture) on the 480x480
global map (5 cm cells), mapping it with a 79 deg / 5 m ray-cast sensor, and drives to a
random long-term goal inside the 240x240 local window, re-drawn every 25 steps or when
reached (the random-goal agent's loop). Every plan() call is timed; the same episodes are
replayed with field re-use off and with neither window nor re-use (SemExp-style full-map
planning each step). Worst cases: a recompute on the largest window a local-window goal
gives, a full-map recompute, and the complete fallback chain for an enclosed goal.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
for _name in THREAD_ENV_VARS:  # before numpy loads (script entry only, not a library)
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

from objnav.planning import FMMPlanner, PlannerConfig  # noqa: E402
from objnav.types import Action  # noqa: E402
from objnav.eval.provenance import short_commit

CELL_M = 0.05
MAP_CELLS = 480
LOCAL_CELLS = 240
STEP_M = 0.25
TURN_RAD = math.radians(30.0)
AGENT_RADIUS_M = 0.18
HFOV_RAD = math.radians(79.0)
SENSOR_RANGE_M = 5.0
SENSOR_RAYS = 160
GOAL_EVERY = 25
HOUSE_W_M, HOUSE_H_M = 14.0, 10.0


def grid_house(seed: int) -> np.ndarray:
    """(480, 480) bool occupancy: a 14 x 10 m house centred in the map, 6 rooms, doors, furniture."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((MAP_CELLS, MAP_CELLS), dtype=bool)
    w, h = int(HOUSE_W_M / CELL_M), int(HOUSE_H_M / CELL_M)
    r0, c0 = (MAP_CELLS - h) // 2, (MAP_CELLS - w) // 2
    wall = 3  # 15 cm walls
    occ[r0 : r0 + wall, c0 : c0 + w] = occ[r0 + h - wall : r0 + h, c0 : c0 + w] = True
    occ[r0 : r0 + h, c0 : c0 + wall] = occ[r0 : r0 + h, c0 + w - wall : c0 + w] = True
    door = int(0.9 / CELL_M)
    cols = [c0 + w // 3, c0 + 2 * w // 3]
    row = r0 + h // 2
    for c in cols:  # interior walls with one door per room boundary
        occ[r0 : r0 + h, c : c + wall] = True
        for lo, hi in ((r0, row), (row, r0 + h)):
            d = int(rng.integers(lo + 10, hi - door - 10))
            occ[d : d + door, c : c + wall] = False
    occ[row : row + wall, c0 : c0 + w] = True
    for lo, hi in ((c0, cols[0]), (cols[0], cols[1]), (cols[1], c0 + w)):
        d = int(rng.integers(lo + 10, hi - door - 10))
        occ[row : row + wall, d : d + door] = False
    for _ in range(30):  # furniture: boxes 0.4-1.6 m, a few round legs-only tables
        fh, fw = rng.integers(8, 32, 2)
        fr, fc = int(rng.integers(r0 + 8, r0 + h - 8 - fh)), int(rng.integers(c0 + 8, c0 + w - 8 - fw))
        occ[fr : fr + fh, fc : fc + fw] = True
    return occ


def start_pose(navigable: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    free = np.argwhere(navigable)
    return free[rng.integers(len(free))] + 0.5


def sense(occ: np.ndarray, obstacle: np.ndarray, explored: np.ndarray, rc: np.ndarray, heading: float) -> None:
    """Ray-cast the true map: cells along each ray up to the first obstacle become explored."""
    angles = heading + np.linspace(-HFOV_RAD / 2, HFOV_RAD / 2, SENSOR_RAYS)
    t = np.arange(1, int(SENSOR_RANGE_M / CELL_M) * 2) * 0.5
    rows = np.floor(rc[0] + np.sin(angles)[:, None] * t[None, :]).astype(int)
    cols = np.floor(rc[1] + np.cos(angles)[:, None] * t[None, :]).astype(int)
    inside = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
    rows, cols = np.where(inside, rows, 0), np.where(inside, cols, 0)
    hit = occ[rows, cols] & inside
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), t.size)
    seen = (np.arange(t.size)[None, :] <= first[:, None]) & inside
    explored[rows[seen], cols[seen]] = True
    ray_hit = hit.any(axis=1)
    obstacle[rows[ray_hit, first[ray_hit]], cols[ray_hit, first[ray_hit]]] = True


def random_goal(rc: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One cell drawn uniformly from the 240x240 local window around the agent (random-goal policy)."""
    goal = np.zeros((MAP_CELLS, MAP_CELLS), dtype=bool)
    half = LOCAL_CELLS // 2
    lo = np.clip(np.floor(rc).astype(int) - half, 0, MAP_CELLS - LOCAL_CELLS)
    goal[tuple(lo + rng.integers(0, LOCAL_CELLS, 2))] = True
    return goal


def run_episode(cfg: PlannerConfig, seed: int, steps: int) -> tuple[list[float], int, int, dict]:
    """CPU times of every plan() call (ms), collisions, goals reached, planner stats (one episode).

    CPU time (this process's), not wall time: the machine is shared, and a call that waits
    for a core is not slower code. The planner is single-threaded, so the two agree when idle.
    """
    rng = np.random.default_rng(seed)
    occ = grid_house(seed)
    navigable = ndimage.distance_transform_edt(~occ) * CELL_M > AGENT_RADIUS_M + CELL_M / 2
    rc, heading = start_pose(navigable, rng), float(rng.uniform(-math.pi, math.pi))
    obstacle = np.zeros_like(occ)
    explored = np.zeros_like(occ)
    planner = FMMPlanner(cfg)
    times, collisions, reached, goal = [], 0, 0, None
    for step in range(steps):
        sense(occ, obstacle, explored, rc, heading)
        if goal is None or step % GOAL_EVERY == 0:
            goal = random_goal(rc, rng)
        start = time.process_time()
        result = planner.plan(obstacle, goal, rc, heading, False, explored=explored)
        times.append((time.process_time() - start) * 1e3)
        if result.goal_reached:
            goal, reached = None, reached + 1
        if result.action == Action.TURN_LEFT:
            heading += TURN_RAD
        elif result.action == Action.TURN_RIGHT:
            heading -= TURN_RAD
        elif result.action == Action.MOVE_FORWARD:
            delta = STEP_M / CELL_M * np.array([math.sin(heading), math.cos(heading)])
            path = rc[None, :] + np.linspace(0.1, 1.0, 10)[:, None] * delta[None, :]
            if navigable[tuple(np.floor(path).astype(int).T)].all():
                rc = rc + delta
            else:
                collisions += 1
    return times, collisions, reached, dict(planner.stats)


def summarise(times: list[float]) -> dict[str, float]:
    ordered = sorted(times)
    return {
        "mean_ms": statistics.fmean(times),
        "median_ms": statistics.median(times),
        "p90_ms": ordered[int(0.90 * (len(ordered) - 1))],
        "p99_ms": ordered[int(0.99 * (len(ordered) - 1))],
        "max_ms": ordered[-1],
        "calls": len(times),
    }


def best_of(fn, repeats: int = 5) -> float:
    """Smallest CPU time (ms) of ``fn()`` over repeats: the cost without others' load."""
    best = math.inf
    for _ in range(repeats):
        start = time.process_time()
        fn()
        best = min(best, (time.process_time() - start) * 1e3)
    return best


def worst_cases() -> dict[str, float]:
    occ = grid_house(0)
    centre = np.array([MAP_CELLS / 2 + 0.5, MAP_CELLS / 2 + 0.5])
    far = np.zeros_like(occ)
    far[int(centre[0]) + LOCAL_CELLS // 2 - 1, int(centre[1]) + LOCAL_CELLS // 2 - 1] = True  # local corner
    empty = np.zeros_like(occ)
    out = {}
    out["recompute_window_local_corner_ms"] = best_of(
        lambda: FMMPlanner(PlannerConfig()).plan(empty, far, centre, 0.0, False)
    )
    out["recompute_full_map_ms"] = best_of(
        lambda: FMMPlanner(PlannerConfig(use_window=False)).plan(empty, far, centre, 0.0, False)
    )
    boxed = empty.copy()
    r, c = int(centre[0]) + 60, int(centre[1]) + 60
    boxed[r - 10 : r + 11, c - 10] = boxed[r - 10 : r + 11, c + 10] = True
    boxed[r - 10, c - 10 : c + 11] = boxed[r + 10, c - 10 : c + 11] = True
    goal = np.zeros_like(occ)
    goal[r, c] = True
    explored = np.zeros_like(occ)
    explored[int(centre[0]) - 100 : int(centre[0]) + 100, int(centre[1]) - 100 : int(centre[1]) + 100] = True

    def chain() -> None:
        planner = FMMPlanner(PlannerConfig())
        planner.plan(boxed, goal, centre, 0.0, True, explored=explored)

    out["enclosed_goal_chain_ms"] = best_of(chain, repeats=3)
    attempts = FMMPlanner(PlannerConfig()).plan(boxed, goal, centre, 0.0, True, explored=explored).attempts
    out["enclosed_goal_chain"] = ">".join(a.label for a in attempts)  # type: ignore[assignment]
    # The costliest chain: the agent walled in (say by a mapping error), the goal outside, so
    # every stage marches the whole open map before giving up.
    trapped = empty.copy()
    ar, ac = int(centre[0]), int(centre[1])
    trapped[ar - 8 : ar + 9, ac - 8] = trapped[ar - 8 : ar + 9, ac + 8] = True
    trapped[ar - 8, ac - 8 : ac + 9] = trapped[ar + 8, ac - 8 : ac + 9] = True
    outside = np.zeros_like(occ)
    outside[ar + 60, ac + 60] = True
    box_explored = np.zeros_like(occ)
    box_explored[ar - 30 : ar + 31, ac - 30 : ac + 31] = True

    def trapped_chain() -> None:
        FMMPlanner(PlannerConfig()).plan(trapped, outside, centre, 0.0, True, explored=box_explored)

    out["trapped_agent_chain_ms"] = best_of(trapped_chain, repeats=3)
    attempts = FMMPlanner(PlannerConfig()).plan(trapped, outside, centre, 0.0, True, explored=box_explored).attempts
    out["trapped_agent_chain"] = ">".join(a.label for a in attempts)  # type: ignore[assignment]
    return out


def machine() -> dict[str, str]:
    return {"commit": short_commit(), "python": sys.version.split()[0], "machine": platform.platform(),
            "cpus": str(os.cpu_count())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    variants = {
        "window+reuse (default)": PlannerConfig(),
        "  + lookahead steering": PlannerConfig(steering="lookahead"),
        "window, no reuse": PlannerConfig(reuse_field=False),
        "full map every step": PlannerConfig(use_window=False, reuse_field=False),
    }
    report: dict = {"setup": machine(), "typical": {}, "worst": {}}
    for name, cfg in variants.items():
        times, collisions, reached, fmm_runs = [], 0, 0, 0
        for episode in range(args.episodes):
            t, col, got, stats = run_episode(cfg, seed=episode, steps=args.steps)
            times += t
            collisions += col
            reached += got
            fmm_runs += stats["fmm_runs"]
        summary = summarise(times)
        summary.update(fmm_runs_per_call=fmm_runs / len(times), collisions=collisions, goals_reached=reached)
        report["typical"][name] = summary
    report["worst"] = worst_cases()
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"commit {report['setup']['commit']}  {report['setup']['machine']}  cpus {report['setup']['cpus']}")
    print(f"{'variant (ms per plan)':26s} {'mean':>7s} {'median':>7s} {'p90':>7s} {'p99':>7s} {'max':>7s} "
          f"{'fmm/call':>8s} {'bumps':>6s} {'goals':>6s}")
    for name, s in report["typical"].items():
        print(f"{name:26s} {s['mean_ms']:7.2f} {s['median_ms']:7.2f} {s['p90_ms']:7.2f} {s['p99_ms']:7.2f} "
              f"{s['max_ms']:7.2f} {s['fmm_runs_per_call']:8.2f} {s['collisions']:6d} {s['goals_reached']:6d}")
    for key, value in report["worst"].items():
        print(f"{key:40s} {value if isinstance(value, str) else f'{value:.1f}'}")


if __name__ == "__main__":
    main()
