"""Cost of the realistic robot on one thread: ms per depth-noise frame and per noisy step.

    python benchmarks/robot_noise.py [--json] [--frames N]

Depth: ``DepthNoise.apply`` with the LoCoBot settings on frames rendered at 160x120 and
640x480 from seeded poses in a val house (``objnav.sim.house.generate_house``), beside the
render time of the same frames. Motion: ``ActuationNoise.executed`` and
``PoseSensor.update`` per step. Figures are medians over rounds, so load from other
processes hits the compared parts alike.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time

THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
for _name in THREAD_ENV_VARS:  # before numpy loads (script entry only, not a library)
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from objnav.embodiment import CAMERA_HEIGHT_M, FORWARD_STEP_M, Embodiment  # noqa: E402
from objnav.eval.provenance import short_commit  # noqa: E402
from objnav.sim.config import SimConfig  # noqa: E402
from objnav.sim.house import generate_house  # noqa: E402
from objnav.sim.render import Renderer  # noqa: E402
from objnav.task.houses import build_navgrid  # noqa: E402
from objnav.task.noise import ActuationNoise, DepthNoise, PoseSensor  # noqa: E402
from objnav.task.robot_config import RobotConfig  # noqa: E402
from objnav.types import Action  # noqa: E402

HOUSE_SEED = 200_001  # a val house, as in benchmarks/sim_speed.py
RESOLUTIONS = ((160, 120), (640, 480))
ROUNDS = 5
MOTION_STEPS = 2000


def locobot() -> RobotConfig:
    robot = RobotConfig()
    for part in (robot.actuation, robot.depth, robot.pose):
        part.enabled = True
    return robot


def poses(scene, cfg: SimConfig, count: int, seed: int) -> list[tuple[float, float, float]]:
    grid = build_navgrid(scene, cfg, Embodiment())
    cells = np.argwhere(grid.navigable)
    rng = np.random.default_rng(seed)
    picks = cells[rng.choice(len(cells), count, replace=False)]
    out = []
    for row, col in picks:
        x, y = grid.cell_to_world(np.array([row, col]))
        out.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    return out


def time_depth(scene, robot: RobotConfig, width: int, height: int, frames: int) -> dict[str, float]:
    cfg = SimConfig(width=width, height=height)
    renderer = Renderer.from_config(scene, cfg)
    model = DepthNoise(robot.depth, (cfg.depth_min_m, cfg.depth_max_m))
    rng = np.random.default_rng(0)
    render_ms, noise_ms = [], []
    views = poses(scene, cfg, frames, seed=0)
    for _ in range(ROUNDS):
        start = time.perf_counter()
        depths = [renderer.render(x, y, th, CAMERA_HEIGHT_M).depth for x, y, th in views]
        render_ms.append((time.perf_counter() - start) * 1000 / frames)
        start = time.perf_counter()
        for depth in depths:
            model.apply(depth, rng)
        noise_ms.append((time.perf_counter() - start) * 1000 / frames)
    render, noise = statistics.median(render_ms), statistics.median(noise_ms)
    return {"render_ms": render, "depth_noise_ms": noise, "ratio": noise / render}


def time_motion(robot: RobotConfig) -> dict[str, float]:
    actuation, sensor = ActuationNoise(robot.actuation), PoseSensor(robot.pose)
    rng = np.random.default_rng(0)
    act_us, pose_us = [], []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for _ in range(MOTION_STEPS):
            actuation.executed(FORWARD_STEP_M, 0.0, rng)
        act_us.append((time.perf_counter() - start) * 1e6 / MOTION_STEPS)
        start = time.perf_counter()
        for _ in range(MOTION_STEPS):
            sensor.update(Action.MOVE_FORWARD, (FORWARD_STEP_M, 0.0, 0.0), rng)
        pose_us.append((time.perf_counter() - start) * 1e6 / MOTION_STEPS)
    return {"actuation_us": statistics.median(act_us), "pose_sensor_us": statistics.median(pose_us)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    robot = locobot()
    scene = generate_house(HOUSE_SEED)
    report = {
        "commit": short_commit(),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}",
        "load_1min": os.getloadavg()[0],
        "depth": {f"{w}x{h}": time_depth(scene, robot, w, h, args.frames) for w, h in RESOLUTIONS},
        "motion": time_motion(robot),
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"commit {report['commit']}  {report['machine']}  load {report['load_1min']:.1f}")
    for name, d in report["depth"].items():
        print(f"{name:>8}: render {d['render_ms']:.2f} ms/frame, depth noise {d['depth_noise_ms']:.2f} ms/frame "
              f"({d['ratio']:.2f} of the render)")
    m = report["motion"]
    print(f"actuation noise {m['actuation_us']:.1f} us/step, pose sensor {m['pose_sensor_us']:.1f} us/step")


if __name__ == "__main__":
    main()
