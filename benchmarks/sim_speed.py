"""Simulator speed on one thread: full frames/s vs. the raw Embree ray-cast rate.

    python benchmarks/sim_speed.py [--json] [--scene house|synthetic|PATH.glb] [--seconds S]

For each resolution (160x120, 640x480) it times ``Renderer.render`` (RGB + depth +
semantic + instance) over a fixed, seeded list of navigable-looking poses, and beside it
``EmbreeScene.run(origins, dirs, output=1)`` on the very same precomputed world rays with
nothing else: the ceiling the renderer can reach. Rounds alternate the two so load from
other processes hits both alike; the figures are medians over rounds.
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
from pathlib import Path
from typing import TYPE_CHECKING, Any

from objnav.eval.provenance import short_commit

if TYPE_CHECKING:
    import numpy as np

    from objnav.sim.render import Renderer
    from objnav.sim.scene import Scene

THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
RESOLUTIONS = ((160, 120), (640, 480))
NUM_POSES = 48
POSES_PER_ROUND = 8
POSE_SEED = 0
HOUSE_SEED = 200_001  # a val house (objnav.task.dataset VAL_SEED_BASE + 1): 8114 triangles with v2 clutter
TARGET_TRIANGLES = 6500  # the SPEC's reference house size
MAX_POSE_TRIES = 100_000
CLEARANCE_RAYS = 8  # horizontal rays that check no obstacle is within the agent radius
ENV_EPISODES = 12
ENV_ACTION_P = (0.6, 0.2, 0.2)  # MOVE_FORWARD, TURN_LEFT, TURN_RIGHT


def single_thread() -> None:
    """Pin BLAS/OpenMP (and torch, when loaded) to one thread; must run before numpy is imported."""
    for name in THREAD_ENV_VARS:
        os.environ[name] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


# -- scenes -------------------------------------------------------------------------------


def synthetic_house(seed: int = 0, target_triangles: int = TARGET_TRIANGLES) -> "Scene":
    """A walled 14 x 10 m floor split into six rooms with doorways, filled with box furniture.

    Stands in for a generated house of the SPEC's size (about 6500 triangles): furniture is
    tables and chairs made of boxes (legs, seats, backs) standing on the floor.
    """
    import numpy as np

    from objnav.sim.scene import SceneBuilder

    rng = np.random.default_rng(seed)
    b = SceneBuilder(f"synthetic-{seed}")
    size_x, size_y, wall_h, thick = 14.0, 10.0, 2.7, 0.1

    triangles = 0

    def box(lo: Any, hi: Any, iid: int, color: Any) -> None:
        nonlocal triangles
        triangles += 12
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        corners = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)])
        faces = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                 [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]]
        b.add(np.where(corners == 1, hi, lo), faces, color, iid)

    box((0, 0, -0.05), (size_x, size_y, 0.0), b.new_instance("floor"), (150, 120, 90))
    box((0, 0, wall_h), (size_x, size_y, wall_h + 0.05), b.new_instance("ceiling"), (235, 235, 235))
    walls = b.new_instance("wall")
    for lo, hi in [((0, 0), (size_x, thick)), ((0, size_y - thick), (size_x, size_y)),
                   ((0, 0), (thick, size_y)), ((size_x - thick, 0), (size_x, size_y))]:
        box((*lo, 0), (*hi, wall_h), walls, (210, 205, 195))
    door = 1.0
    for x in (size_x / 3, 2 * size_x / 3):  # interior walls along y, a doorway in each room
        for y0, y1 in ((0, size_y / 2), (size_y / 2, size_y)):
            mid = (y0 + y1) / 2
            box((x, y0, 0), (x + thick, mid - door / 2, wall_h), walls, (200, 200, 185))
            box((x, mid + door / 2, 0), (x + thick, y1, wall_h), walls, (200, 200, 185))
    for x0, x1 in ((0, size_x / 3), (size_x / 3, 2 * size_x / 3), (2 * size_x / 3, size_x)):
        mid = (x0 + x1) / 2
        box((x0, size_y / 2, 0), (mid - door / 2, size_y / 2 + thick, wall_h), walls, (205, 195, 190))
        box((mid + door / 2, size_y / 2, 0), (x1, size_y / 2 + thick, wall_h), walls, (205, 195, 190))

    while triangles < target_triangles:
        x, y = rng.uniform(0.5, size_x - 1.5), rng.uniform(0.5, size_y - 1.5)
        color = rng.integers(40, 230, 3)
        if rng.random() < 0.5:  # chair: four legs, seat, back
            iid = b.new_instance("chair")
            w, seat = rng.uniform(0.4, 0.5), rng.uniform(0.42, 0.48)
            for dx in (0, w - 0.04):
                for dy in (0, w - 0.04):
                    box((x + dx, y + dy, 0), (x + dx + 0.04, y + dy + 0.04, seat), iid, color)
            box((x, y, seat), (x + w, y + w, seat + 0.05), iid, color)
            box((x, y, seat + 0.05), (x + 0.05, y + w, seat + rng.uniform(0.35, 0.5)), iid, color)
        else:  # table: four legs and a top
            iid = b.new_instance("dining table")
            w, d, top = rng.uniform(0.8, 1.4), rng.uniform(0.6, 0.9), rng.uniform(0.7, 0.78)
            for dx in (0, w - 0.06):
                for dy in (0, d - 0.06):
                    box((x + dx, y + dy, 0), (x + dx + 0.06, y + dy + 0.06, top), iid, color)
            box((x, y, top), (x + w, y + d, top + 0.04), iid, color)
    return b.build()


def load_scene(spec: str, seed: int) -> tuple["Scene", str]:
    """The benchmark scene and a note on where it came from."""
    if spec == "synthetic":
        return synthetic_house(seed), "hand-built box house (benchmarks/sim_speed.py)"
    if spec == "house":
        try:
            from objnav.sim.house import generate_house
        except ImportError:
            note = "objnav.sim.house not available yet: hand-built box house instead"
            return synthetic_house(seed), note
        return generate_house(seed), f"generate_house({seed})"
    path = Path(spec)
    if path.suffix.lower() != ".glb" or not path.is_file():
        raise SystemExit(f"--scene must be 'house', 'synthetic' or an existing .glb file, got '{spec}'")
    from objnav.sim import gltf_io  # the scene file reader (glTF binary + labels)

    return gltf_io.load_scene(path), str(path)


# -- poses --------------------------------------------------------------------------------


def navigable_poses(renderer: "Renderer", count: int, seed: int, camera_height: float,
                    agent_radius: float) -> list[tuple[float, float, float]]:
    """Seeded random (x, y, yaw) inside the scene's bounds that look navigable.

    A position qualifies when the ray straight down from the camera first meets floor at
    the floor height (nothing above it) and no horizontal ray at camera and knee height
    meets anything within the agent radius. Works on any labelled mesh.
    """
    import numpy as np

    from objnav.sim.categories import category_id

    scene = renderer.scene
    embree = renderer.embree_scene
    floor_id = category_id("floor")
    lo, hi = scene.bounds
    rng = np.random.default_rng(seed)
    angles = np.linspace(0.0, 2 * math.pi, CLEARANCE_RAYS, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1).astype(np.float32)
    poses: list[tuple[float, float, float]] = []
    for _ in range(MAX_POSE_TRIES):
        if len(poses) == count:
            return poses
        x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        eye = np.array([[x, y, scene.floor_height + camera_height]], dtype=np.float32)
        down = embree.run(eye, np.array([[0, 0, -1]], dtype=np.float32), output=1)
        prim = int(down["primID"][0])
        if prim < 0 or scene.face_semantic[prim] != floor_id:
            continue
        if abs(float(down["tfar"][0]) - camera_height) > 0.05:
            continue
        origins = np.concatenate([np.repeat(eye, CLEARANCE_RAYS, 0),
                                  np.repeat(eye - [[0, 0, camera_height * 0.7]], CLEARANCE_RAYS, 0)])
        dists = embree.run(origins.astype(np.float32), np.concatenate([ring, ring]), query="DISTANCE")
        if np.all(dists > agent_radius):
            poses.append((float(x), float(y), float(rng.uniform(0, 2 * math.pi))))
    raise SystemExit(f"found only {len(poses)} navigable-looking poses in scene '{scene.name}'")


# -- timing -------------------------------------------------------------------------------


def time_resolution(renderer: "Renderer", poses: list[tuple[float, float, float]], width: int, height: int,
                    camera_height: float, seconds: float) -> dict[str, float]:
    """Frames/s of full rendering and of the raw ray cast over the same poses and rays.

    Short rounds of POSES_PER_ROUND poses alternate raw and full, cycling through the
    pose list. ``*_fps`` is the best round by wall clock (least disturbed by other
    processes, as ``timeit`` takes the minimum), with medians beside it; ``*_fps_cpu``
    divides all frames by this thread's CPU time.
    """
    from objnav.types import CameraIntrinsics

    intrinsics = CameraIntrinsics.from_hfov(width, height, renderer.intrinsics.hfov_deg)
    embree = renderer.embree_scene
    rays = [renderer.world_rays(x, y, yaw, camera_height, intrinsics=intrinsics) for x, y, yaw in poses]
    renderer.render(*poses[0], camera_height, intrinsics=intrinsics)  # warm caches
    embree.run(*rays[0], output=1)
    raw_rates, full_rates = [], []
    raw_cpu = full_cpu = 0.0
    frames = 0
    deadline = time.perf_counter() + seconds
    start_pose = 0
    while time.perf_counter() < deadline or start_pose < 2 * len(poses):
        chunk = [(start_pose + k) % len(poses) for k in range(POSES_PER_ROUND)]
        start_pose += POSES_PER_ROUND
        c0, t0 = time.thread_time(), time.perf_counter()
        for i in chunk:
            embree.run(*rays[i], output=1)
        c1, t1 = time.thread_time(), time.perf_counter()
        for i in chunk:
            x, y, yaw = poses[i]
            renderer.render(x, y, yaw, camera_height, intrinsics=intrinsics)
        c2, t2 = time.thread_time(), time.perf_counter()
        raw_rates.append(len(chunk) / (t1 - t0))
        full_rates.append(len(chunk) / (t2 - t1))
        raw_cpu += c1 - c0
        full_cpu += c2 - c1
        frames += len(chunk)
    raw, full = max(raw_rates), max(full_rates)
    return {
        "render_fps": full,
        "raw_embree_fps": raw,
        "ratio": full / raw,
        "render_fps_median": statistics.median(full_rates),
        "raw_embree_fps_median": statistics.median(raw_rates),
        # Frames per second of this thread's CPU time (user + system, so page faults count):
        # insensitive to other processes taking the cores.
        "render_fps_cpu": frames / full_cpu,
        "raw_embree_fps_cpu": frames / raw_cpu,
        "ratio_cpu": raw_cpu / full_cpu,
        "render_ms": 1e3 / full,
        "raw_embree_ms": 1e3 / raw,
        "raw_mrays_per_s": raw * width * height / 1e6,
        "rounds": len(raw_rates),
    }


# -- env steps ----------------------------------------------------------------------------


def env_steps_per_second(scene: "Scene", width: int, height: int, seconds: float,
                         num_episodes: int = ENV_EPISODES, seed: int = POSE_SEED) -> dict[str, float]:
    """Steps/s of :class:`ObjectNavEnv` on ``scene`` with random moves and turns (one thread).

    The scene is written to a temporary folder and episodes are sampled on its navigable
    grid, so this is the whole step: actuation, collision check, rendering, pose, metrics.
    STOP is never chosen (it would end episodes early); resets after the 500-step limit are
    included in the time, the first reset (house loading, navgrid) is not.
    """
    import tempfile

    import numpy as np

    from objnav.embodiment import Embodiment
    from objnav.sim.config import SimConfig
    from objnav.sim.gltf_io import save_scene
    from objnav.task.env import ObjectNavEnv
    from objnav.task.houses import build_navgrid
    from objnav.task.sampling import sample_episodes
    from objnav.types import Action

    cfg = SimConfig(width=width, height=height)
    rng = np.random.default_rng(seed)
    moves = np.array([Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT])
    with tempfile.TemporaryDirectory(prefix="objnav-bench-") as folder:
        scene_id = "bench.glb"
        save_scene(scene, Path(folder) / scene_id)
        episodes = sample_episodes(scene, build_navgrid(scene, cfg, Embodiment()), num_episodes, rng, scene_id=scene_id)
        env = ObjectNavEnv(episodes, folder, sim_cfg=cfg)
        env.reset(seed=seed)
        steps = episodes_done = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            _, _, terminated, truncated, _ = env.step(int(rng.choice(moves, p=ENV_ACTION_P)))
            steps += 1
            if terminated or truncated:
                episodes_done += 1
                env.reset()
        elapsed = time.perf_counter() - start
        env.close()
    return {"steps_per_s": steps / elapsed, "steps": steps, "episodes_ended": episodes_done}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--scene", default="house", help="'house' (generate_house), 'synthetic' or PATH.glb")
    parser.add_argument("--seed", type=int, default=HOUSE_SEED, help="house seed for 'house'/'synthetic'")
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds per resolution")
    args = parser.parse_args(argv)
    if args.seconds <= 0:
        parser.error("--seconds must be positive")

    single_thread()
    from objnav.embodiment import Embodiment
    from objnav.sim.config import SimConfig
    from objnav.sim.render import Renderer, tune_malloc_for_frames

    cfg, body = SimConfig(), Embodiment()
    scene, source = load_scene(args.scene, args.seed)
    renderer = Renderer.from_config(scene, cfg)
    poses = navigable_poses(renderer, NUM_POSES, POSE_SEED, body.camera_height_m, body.agent_radius_m)
    result: dict[str, Any] = {
        "scene": scene.name,
        "scene_source": source,
        "triangles": scene.num_triangles,
        "poses": len(poses),
        "threads": 1,
        "commit": short_commit(),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}",
        "resolutions": {},
    }
    # First with the default allocator (what a plain Renderer gets), then with
    # tune_malloc_for_frames() (process-wide, cannot be undone, hence second).
    for malloc in ("default", "tuned"):
        if malloc == "tuned" and not tune_malloc_for_frames():
            continue
        for width, height in RESOLUTIONS:
            figures = time_resolution(renderer, poses, width, height, body.camera_height_m, args.seconds)
            result["resolutions"].setdefault(f"{width}x{height}", {})[f"{malloc}_malloc"] = figures
    result["env_steps_per_s"] = {}
    for width, height in RESOLUTIONS:
        result["env_steps_per_s"][f"{width}x{height}"] = env_steps_per_second(scene, width, height, args.seconds)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"scene {result['scene']} ({source}): {result['triangles']} triangles, "
              f"{len(poses)} poses, 1 thread, commit {result['commit']}")
        print(f"{'resolution':>10} {'malloc':>7} {'render fps':>11} {'raw embree fps':>15} {'ratio':>6} "
              f"{'render ms':>10} {'raw ms':>8} {'Mrays/s':>8} {'median fps render/raw':>22} "
              f"{'CPU-time fps render/raw (ratio)':>32}")
        for name, by_malloc in result["resolutions"].items():
            for malloc, f in by_malloc.items():
                print(f"{name:>10} {malloc.split('_')[0]:>7} {f['render_fps']:11.1f} {f['raw_embree_fps']:15.1f} "
                      f"{f['ratio']:6.2f} {f['render_ms']:10.2f} {f['raw_embree_ms']:8.2f} "
                      f"{f['raw_mrays_per_s']:8.2f} "
                      f"{f['render_fps_median']:13.1f} / {f['raw_embree_fps_median']:<6.1f} "
                      f"{f['render_fps_cpu']:15.1f} / {f['raw_embree_fps_cpu']:.1f} ({f['ratio_cpu']:.2f})")
        malloc_note = "tuned malloc" if tune_malloc_for_frames() else "default malloc"
        for name, e in result["env_steps_per_s"].items():
            print(f"env steps/s at {name} (ObjectNavEnv.step, random moves/turns, {malloc_note}): "
                  f"{e['steps_per_s']:.1f} ({e['steps']} steps, {e['episodes_ended']} episodes ended)")
    return result


if __name__ == "__main__":
    main()
