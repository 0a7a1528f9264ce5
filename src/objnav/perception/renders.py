"""Training and val frames for the segmenter: renders of the dataset's houses at random poses.

Frames come from one split's houses (train for training, val only for the val loss and
the report), at navigable poses drawn from ``np.random.default_rng([seed, house_seed])``,
so a frame set is the same for any order of houses and any run. A share of the poses
looks at a goal object from a random navigable spot within a distance band (heading
towards it, jittered inside the field of view); the rest are uniform over the navigable
area with a uniform heading, as an exploring agent sees the house. The camera height,
tilt, resolution, FOV and texture noise are the profile's (``embodiment``, ``sim``), exactly what the
agents see. Labels: 0 background, g + 1 goal g (the network's classes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from objnav.perception.config import SegmenterTrainConfig
from objnav.sim.categories import GOAL_CATEGORIES, semantic_to_goal_lut
from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.task.dataset import SplitSpec, ensure_dataset, split_spec
from objnav.task.houses import House, HouseCache
from objnav.task.noise import DepthNoise
from objnav.task.robot_config import DepthNoiseConfig

# Heading jitter around the object direction, as a share of half the horizontal FOV.
AIM_JITTER_SHARE = 0.8
# Stream of the depth noise drawn over a frame set (beside the poses' [seed, house_seed]).
DEPTH_NOISE_STREAM = 0x64657074
# Tries to find a navigable spot in the distance band of an object before a uniform pose.
AIM_TRIES = 20


@dataclass
class FrameSet:
    """N rendered frames: inputs and labels (instance ids only when asked for)."""

    rgb: np.ndarray  # (N, H, W, 3) uint8
    depth: np.ndarray  # (N, H, W) float16 metres
    labels: np.ndarray  # (N, H, W) uint8: 0 background, g + 1 goal g
    instance: np.ndarray | None  # (N, H, W) int32 or None
    house: np.ndarray  # (N,) int32 index into ``houses``
    houses: tuple[str, ...]
    depth_max_m: float
    semantic: np.ndarray | None = None  # (N, H, W) uint8 category ids (with the instance ids)
    # (N, H, W) float32 metres as a noisy depth sensor reads them, the segmenter's input; None:
    # the true depth. Labels and object distances always come from the true ``depth``.
    sensor_depth: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def subset(self, index: np.ndarray) -> "FrameSet":
        return FrameSet(self.rgb[index], self.depth[index], self.labels[index],
                        None if self.instance is None else self.instance[index], self.house[index],
                        self.houses, self.depth_max_m, None if self.semantic is None else self.semantic[index],
                        None if self.sensor_depth is None else self.sensor_depth[index])

    def input_depth(self, i: int) -> np.ndarray:
        """(H, W) float32 depth of frame ``i`` as the segmenter receives it."""
        source = self.depth if self.sensor_depth is None else self.sensor_depth
        return source[i].astype(np.float32)


def with_depth_noise(frames: FrameSet, cfg: DepthNoiseConfig, depth_range: tuple[float, float],
                     seed: int) -> FrameSet:
    """``frames`` with ``sensor_depth`` drawn from the robot's depth noise model (one
    deterministic stream per ``seed``), so perception is assessed on what a noisy sensor gives."""
    noise = DepthNoise(cfg, depth_range)
    rng = np.random.default_rng([seed, DEPTH_NOISE_STREAM])
    noisy = np.stack([noise.apply(d.astype(np.float32), rng) for d in frames.depth])
    return replace(frames, sensor_depth=noisy)


def goal_labels(semantic: np.ndarray) -> np.ndarray:
    """Semantic ids -> network classes (0 background, g + 1 goal g), uint8."""
    return (semantic_to_goal_lut()[semantic] + 1).astype(np.uint8)


def sample_poses(house: House, n: int, rng: np.random.Generator, tcfg: SegmenterTrainConfig,
                 hfov_deg: float) -> np.ndarray:
    """(n, 3) world poses (x, y, yaw): object-aimed for a share, uniform for the rest."""
    grid = house.navgrid
    cells = np.argwhere(grid.navigable)
    centres = grid.cell_to_world(cells)
    objects = [o for o in house.scene.objects if o.category in GOAL_CATEGORIES]
    categories = sorted({o.category for o in objects})
    jitter = AIM_JITTER_SHARE * math.radians(hfov_deg) / 2.0
    poses = np.empty((n, 3), dtype=np.float64)
    for i in range(n):
        xy, yaw = centres[rng.integers(len(centres))], rng.uniform(-math.pi, math.pi)
        if objects and rng.random() < tcfg.object_view_share:
            # Category first, then an instance of it: rare categories are seen as often as chairs.
            cat = categories[rng.integers(len(categories))]
            members = [o for o in objects if o.category == cat]
            target = members[rng.integers(len(members))].center[:2]
            dist = np.linalg.norm(centres - target, axis=1)
            band = np.flatnonzero((dist >= tcfg.object_view_min_m) & (dist <= tcfg.object_view_max_m))
            if band.size:
                xy = centres[band[rng.integers(band.size)]]
                yaw = math.atan2(target[1] - xy[1], target[0] - xy[0]) + rng.uniform(-jitter, jitter)
        poses[i] = (xy[0], xy[1], yaw)
    return poses


def render_split(
    root: Path | str,
    split: str | SplitSpec,
    sim_cfg: SimConfig,
    body: Embodiment,
    tcfg: SegmenterTrainConfig,
    frames_per_house: int,
    seed: int,
    with_instance: bool = False,
    houses: int | None = None,
    progress: bool = True,
) -> FrameSet:
    """Render ``frames_per_house`` frames of each house of ``split`` (the first ``houses`` if given)."""
    root = Path(root)
    ensure_dataset(root, split, progress=progress)
    spec = split_spec(split)
    seeds = spec.house_seeds[:houses] if houses else spec.house_seeds
    cache = HouseCache(root / "scenes", sim_cfg, body, max_houses=1)
    h, w, n = sim_cfg.height, sim_cfg.width, frames_per_house * len(seeds)
    rgb = np.empty((n, h, w, 3), np.uint8)
    depth = np.empty((n, h, w), np.float16)
    labels = np.empty((n, h, w), np.uint8)
    instance = np.empty((n, h, w), np.int32) if with_instance else None
    semantic = np.empty((n, h, w), np.uint8) if with_instance else None
    house_index = np.repeat(np.arange(len(seeds), dtype=np.int32), frames_per_house)
    names = tuple(spec.house_name(s) for s in seeds)
    k = 0
    for hs, name in tqdm(list(zip(seeds, names)), desc=f"render {spec.name}", unit="house", disable=not progress):
        house = cache.get(f"{spec.name}/{name}.glb")
        rng = np.random.default_rng([seed, hs])
        for x, y, yaw in sample_poses(house, frames_per_house, rng, tcfg, sim_cfg.hfov_deg):
            frame = house.renderer.render(x, y, yaw, body.camera_height_m, sim_cfg.camera_tilt_deg)
            rgb[k], depth[k], labels[k] = frame.rgb, frame.depth, goal_labels(frame.semantic)
            if instance is not None:
                instance[k], semantic[k] = frame.instance, frame.semantic
            k += 1
    return FrameSet(rgb, depth, labels, instance, house_index, names, float(sim_cfg.depth_max_m), semantic)
