"""Semantic mapper: map quality against a generated house's plan, and speed per frame.

    .venv/bin/python benchmarks/mapping.py [--seed 0] [--threads 2,1] [--json]

A tour of the house (every room centre, a 360 degree spin in each, 0.25 m moves and 30
degree turns between them, as the agent moves) is rendered with ground-truth semantics
and exact poses; the tour starts at a navigable cell centre facing +x, so map cells are the
world's 5 cm cells shifted by half a cell. Ground truth, rasterised here on the map's cells
from the scene's triangles (:func:`objnav.sim.raster.band_cells`):

- plan obstacle: cells touched by geometry between 0.1 m and 0.88 m (the mapper's band,
  as the navigable grid's obstacles);
- plan category c: cells touched by a triangle of category c at any height (footprint);
- dense reference: the cells of the surface points of a 4x denser rendering of the same
  poses, projected with the renderer's camera model (not the mapper's code): "seen" (any
  point), "low" (a point no higher than 0.88 m: floor or obstacle band), per category.

Scores: explored IoU = mapped explored vs reference "seen"; obstacle IoU vs the plan over
"low" | mapped obstacles (cells where obstacle-or-free can be seen at all); category IoU
vs the plan footprint over "seen" | mapped explored (a thin tv's hidden back half counts
as missed); visible category IoU vs the reference's category cells. Speed:
``SemanticMapper.update`` per frame at batch 1 with ``--threads`` torch threads (the
segmenter is timed apart).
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
from dataclasses import replace

import numpy as np
import torch

from objnav.eval.provenance import short_commit
from objnav.mapping import EXPLORED, FIRST_CATEGORY, OBSTACLE, MappingConfig, SemanticMapper, policy_input
from objnav.perception import GroundTruthSegmenter
from objnav.sim.categories import GOAL_CATEGORIES, goal_semantic_id
from objnav.embodiment import AGENT_HEIGHT_M, CAMERA_HEIGHT_M, OBSTACLE_MIN_HEIGHT_M
from objnav.sim.config import DEPTH_MAX_M, DEPTH_MIN_M, HFOV_DEG
from objnav.sim.house import generate_house
from objnav.sim.navgrid import NavGrid
from objnav.sim.raster import Grid, band_cells
from objnav.sim.render import Renderer, camera_to_world
from objnav.sim.scene import Scene
from objnav.types import FAR_TOLERANCE_M, CameraIntrinsics, CameraPose, Observations

STEP_M = 0.25
TURN_RAD = math.radians(30.0)
SPIN_TURNS = 12
WARMUP_FRAMES = 5
POLICY_REPEATS = 20
REFERENCE_SCALE = 4  # the explored reference renders this many times more rows and columns
GOALS = {"obstacle_iou": 0.8, "category_iou": 0.7, "ms_per_frame": 10.0}


# -- the tour ---------------------------------------------------------------------------


def _descend(field: np.ndarray, start: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from ``start`` down the geodesic field to a target (value 0), 8-connected."""
    path = [start]
    r, c = start
    while field[r, c] > 0:
        best = min(
            ((field[r + dr, c + dc], (r + dr, c + dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
             if (dr or dc) and 0 <= r + dr < field.shape[0] and 0 <= c + dc < field.shape[1]),
            key=lambda t: t[0],
        )
        if not best[0] < field[r, c]:
            break
        r, c = best[1]
        path.append((r, c))
    return path


def _turn_towards(yaw: float, target: float) -> list[float]:
    """Headings of 30 degree turns from ``yaw`` until within half a turn of ``target``."""
    out = []
    while True:
        diff = math.remainder(target - yaw, 2 * math.pi)
        if abs(diff) <= TURN_RAD / 2:
            return out
        yaw += math.copysign(TURN_RAD, diff)
        out.append(yaw)


def plan_tour(scene: Scene, nav: NavGrid) -> tuple[np.ndarray, list[tuple[float, float, float]]]:
    """The start corner (x, y) and the world poses (x, y, yaw) of the whole tour."""
    centres = [np.mean(np.asarray(room.polygon), axis=0) for room in scene.rooms]
    cells = [tuple(nav.world_to_cell(nav.snap(c)).tolist()) for c in centres]
    start_rc = cells[0]
    start = nav.cell_to_world(np.array(start_rc))
    poses = [(float(start[0]), float(start[1]), 0.0)]
    here, yaw, todo = start_rc, 0.0, list(cells[1:])
    for k in range(1, SPIN_TURNS):
        poses.append((poses[0][0], poses[0][1], k * TURN_RAD))
    while todo:
        target = np.zeros(nav.shape, bool)
        for t in todo:
            target[t] = True
        field = nav.geodesic_field(target)
        if not np.isfinite(field[here]):
            break
        path = _descend(field, here)
        reached = path[-1]
        todo = [t for t in todo if t != reached]
        waypoints = path[::int(round(STEP_M / nav.cell_m))][1:] + [reached]
        pos = np.array(poses[-1][:2])
        for wp in waypoints:
            xy = nav.cell_to_world(np.array(wp))
            if np.linalg.norm(xy - pos) < 1e-6:
                continue
            for y_ in _turn_towards(yaw, math.atan2(xy[1] - pos[1], xy[0] - pos[0])):
                yaw = y_
                poses.append((float(pos[0]), float(pos[1]), yaw))
            pos = xy
            poses.append((float(pos[0]), float(pos[1]), yaw))
        for _ in range(SPIN_TURNS - 1):
            yaw += TURN_RAD
            poses.append((float(pos[0]), float(pos[1]), yaw))
        here = reached
    return start, poses


# -- ground truth -----------------------------------------------------------------------


def map_grid(start: np.ndarray, cfg: MappingConfig) -> Grid:
    """The global map's cells as a world raster grid (start frame = world shifted, yaw 0)."""
    origin = np.asarray(start) - cfg.global_cells / 2 * cfg.cell_m
    return Grid((float(origin[0]), float(origin[1])), cfg.cell_m, (cfg.global_cells, cfg.global_cells))


def plan_maps(scene: Scene, start: np.ndarray, cfg: MappingConfig) -> dict[str, np.ndarray]:
    """Ground truth on the map's cells: obstacle band and per-goal-category footprints."""
    grid = map_grid(start, cfg)
    tri = scene.vertices.astype(np.float64)[scene.faces]
    fh = float(scene.floor_height)
    out = {"obstacle": band_cells(grid, tri, fh + OBSTACLE_MIN_HEIGHT_M, fh + AGENT_HEIGHT_M)}
    for g, name in enumerate(GOAL_CATEGORIES):
        faces = scene.face_semantic == goal_semantic_id(g)
        if faces.any():
            out[name] = band_cells(grid, tri[faces], -np.inf, np.inf)
    return out


def dense_reference(renderer: Renderer, poses, start: np.ndarray, intr: CameraIntrinsics,
                    cfg: MappingConfig) -> dict[str, np.ndarray]:
    """What a dense view sees, per map cell, projected with the renderer's camera model.

    ``seen``: any surface point; ``low``: a point at most the obstacle band's top high
    (floor or obstacle: the cells where obstacle-or-free is decidable); one entry per goal
    category: points of that category.
    """
    g, half = cfg.global_cells, cfg.global_cells / 2
    out = {"seen": np.zeros((g, g), bool), "low": np.zeros((g, g), bool)}
    out.update({name: np.zeros((g, g), bool) for name in GOAL_CATEGORIES})
    rays = intr.pixel_rays().reshape(-1, 3).astype(np.float64)
    for x, y, yaw in poses:
        frame = renderer.render(x, y, yaw, CAMERA_HEIGHT_M, intrinsics=intr)
        depth = frame.depth.reshape(-1).astype(np.float64)
        hit = depth < DEPTH_MAX_M - FAR_TOLERANCE_M
        pts = (rays[hit] * depth[hit, None]) @ camera_to_world(yaw).T + [x, y, CAMERA_HEIGHT_M]
        cols = np.floor((pts[:, 0] - start[0]) / cfg.cell_m + half).astype(int)
        rows = np.floor((pts[:, 1] - start[1]) / cfg.cell_m + half).astype(int)
        ok = (rows >= 0) & (rows < g) & (cols >= 0) & (cols < g)
        sem = frame.semantic.reshape(-1)[hit]
        out["seen"][rows[ok], cols[ok]] = True
        low = ok & (pts[:, 2] <= AGENT_HEIGHT_M)
        out["low"][rows[low], cols[low]] = True
        for c, name in enumerate(GOAL_CATEGORIES):
            sel = ok & (sem == goal_semantic_id(c))
            out[name][rows[sel], cols[sel]] = True
    return out


def iou(pred: np.ndarray, truth: np.ndarray, region: np.ndarray | None = None) -> float:
    p, t = (pred, truth) if region is None else (pred & region, truth & region)
    union = (p | t).sum()
    return float((p & t).sum() / union) if union else float("nan")


# -- mapping and timing -----------------------------------------------------------------


def build_map(cfg: MappingConfig, observations: list[Observations], masks: list[np.ndarray]):
    """Map every frame at batch 1; returns the state and per-frame (wall ms, process CPU ms)."""
    mapper = SemanticMapper(cfg)
    state = mapper.new_state(1)
    wall, cpu = [], []
    for obs, m in zip(observations, masks):
        depth, mk = obs.depth[None], m[None]
        pose = np.asarray(obs.pose, np.float32)[None]
        t0, c0 = time.perf_counter(), time.process_time()
        mapper.update(state, depth, mk, pose, obs.intrinsics, obs.camera, obs.depth_range)
        wall.append((time.perf_counter() - t0) * 1000)
        cpu.append((time.process_time() - c0) * 1000)
    return state, wall, cpu


def timing(cfg: MappingConfig, observations, masks, threads: int, repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` median and mean ms per frame (the first frames warm caches up)."""
    torch.set_num_threads(threads)
    runs = []
    for _ in range(repeats):
        state, wall, cpu = build_map(cfg, observations, masks)
        skip = min(WARMUP_FRAMES, len(wall) - 1)
        runs.append((statistics.median(wall[skip:]), statistics.fmean(wall[skip:]), statistics.fmean(cpu[skip:])))
    t0 = time.perf_counter()
    for _ in range(POLICY_REPEATS):
        policy_input(state, 0, cfg)
    return {
        "threads": threads,
        "ms_per_frame_median": round(min(r[0] for r in runs), 3),
        "ms_per_frame_mean": round(min(r[1] for r in runs), 3),
        "cpu_ms_per_frame_mean": round(min(r[2] for r in runs), 3),
        "policy_input_ms": round((time.perf_counter() - t0) * 1000 / POLICY_REPEATS, 3),
    }


def scores(state, plan: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> dict[str, float]:
    """IoUs of the map (see the module docstring for the regions)."""
    maps = state.maps[0].numpy() > 0.5
    explored = maps[EXPLORED]
    region = ref["seen"] | explored
    out = {
        "explored_iou": iou(explored, ref["seen"]),
        "obstacle_iou": iou(maps[OBSTACLE], plan["obstacle"], ref["low"] | maps[OBSTACLE]),
    }
    plan_ious, visible_ious = [], []
    for g, name in enumerate(GOAL_CATEGORIES):
        if name in plan and (plan[name] & region).any():
            out[f"{name}_iou"] = iou(maps[FIRST_CATEGORY + g], plan[name], region)
            out[f"{name}_visible_iou"] = iou(maps[FIRST_CATEGORY + g], ref[name])
            plan_ious.append(out[f"{name}_iou"])
            visible_ious.append(out[f"{name}_visible_iou"])
    out["category_iou_mean"] = float(np.mean(plan_ious)) if plan_ious else float("nan")
    out["category_visible_iou_mean"] = float(np.mean(visible_ious)) if visible_ious else float("nan")
    return out


def _log(quiet: bool, msg: str, since: float) -> float:
    if not quiet:
        print(f"[{time.perf_counter() - since:6.1f} s] {msg}", file=sys.stderr)
    return time.perf_counter()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="house seed")
    ap.add_argument("--threads", default="2,1", help="torch thread counts to time, comma-separated")
    ap.add_argument("--repeats", type=int, default=3, help="timing runs per thread count (best kept)")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--max-frames", type=int, default=0, help="cut the tour (0 = all)")
    ap.add_argument("--speed-only", action="store_true", help="skip the quality scores (no dense reference)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    thread_counts = [int(v) for v in args.threads.split(",")]
    torch.set_num_threads(thread_counts[0])

    t = time.perf_counter()
    scene = generate_house(args.seed)
    nav = NavGrid.from_scene(scene, agent_height_m=AGENT_HEIGHT_M)
    start, poses = plan_tour(scene, nav)
    t = _log(args.json, f"house {args.seed}, {len(poses)} poses", t)
    if args.max_frames:
        poses = poses[: args.max_frames]
    intr = CameraIntrinsics.from_hfov(args.width, args.height, HFOV_DEG)
    renderer = Renderer(scene, intr, depth_range=(DEPTH_MIN_M, DEPTH_MAX_M), rgb_noise=0.0)
    segmenter = GroundTruthSegmenter()
    observations, masks, seg_ms = [], [], []
    for x, y, yaw in poses:
        f = renderer.render(x, y, yaw, CAMERA_HEIGHT_M)
        obs = Observations(rgb=f.rgb, depth=f.depth, pose=np.array([x - start[0], y - start[1], yaw]), goal=0,
                           intrinsics=intr, camera=CameraPose(CAMERA_HEIGHT_M, 0.0), semantic=f.semantic,
                           depth_range=(DEPTH_MIN_M, DEPTH_MAX_M))
        t0 = time.perf_counter()
        masks.append(segmenter.predict(obs))
        seg_ms.append((time.perf_counter() - t0) * 1000)
        observations.append(obs)

    t = _log(args.json, "rendered", t)
    cfg = MappingConfig()
    quality: dict[str, object] = {}
    if not args.speed_only:
        plan = plan_maps(scene, start, cfg)
        dense = CameraIntrinsics.from_hfov(args.width * REFERENCE_SCALE, args.height * REFERENCE_SCALE, HFOV_DEG)
        reference = dense_reference(renderer, poses, start, dense, cfg)
        t = _log(args.json, "plan and dense reference", t)
        state, _, _ = build_map(cfg, observations, masks)
        no_fill_state, _, _ = build_map(replace(cfg, fill_max_gap_m=0.0), observations, masks)
        quality = {k: round(v, 4) for k, v in scores(state, plan, reference).items()}
        quality["without_gap_fill"] = {k: round(v, 4) for k, v in scores(no_fill_state, plan, reference).items()}
        t = _log(args.json, "mapped", t)
    speed = [timing(cfg, observations, masks, n, args.repeats) for n in thread_counts]
    t = _log(args.json, "timed", t)
    report = {
        "command": "benchmarks/mapping.py " + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
                                                       if k not in ("json", "speed_only"))
                   + (" --speed-only" if args.speed_only else ""),
        "commit": short_commit(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}",
        "house_seed": args.seed,
        "frames": len(observations),
        "resolution": f"{args.width}x{args.height}",
        "speed": speed,
        "segmenter_ms_per_frame": round(statistics.median(seg_ms), 3),
        **quality,
        "goals": GOALS,
    }
    if args.json:
        print(json.dumps(report))
        return
    for key, value in report.items():
        print(f"{key:>25}: {value}")


if __name__ == "__main__":
    main()
