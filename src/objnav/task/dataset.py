"""The default ObjectNav dataset: procedural houses and episodes, deterministic from seeds.

Layout under ``root`` (default ``data/objnav_v2``, relative to the working directory)::

    manifest.json                              generator version, seeds, settings, counts
    scenes/<split>/<house>.glb                 the mesh (glTF, labelled nodes)
    scenes/<split>/<house>.json                layout sidecar (rooms, doors, objects)
    scenes/<split>/<house>.navgrid.npz         cached navigable grid (derivable from the mesh)
    episodes/<split>/<split>.json.gz           Habitat split file (category maps, no episodes)
    episodes/<split>/content/<house>.json.gz   the house's episodes and goals (Habitat layout)

Episode ``scene_id`` s are ``"<split>/<house>.glb"``, relative to ``root/scenes`` (Habitat's
scenes_dir). House seeds of the splits are disjoint (named constants below); episodes of a
house come from ``np.random.default_rng([episode_seed, house_seed])``, so any subset of
houses builds the same files in any order, and a second build is byte-identical.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Iterable, Sequence

import numpy as np

from objnav.embodiment import Embodiment
from objnav.errors import UserError
from objnav.sim.config import SimConfig
from objnav.task.config import DEFAULT_DATASET_ROOT, DatasetSplit
from objnav.sim.gltf_io import load_scene, save_scene
from objnav.task.episodes import (
    CONTENT_DIR,
    EPISODE_SUFFIX,
    Episode,
    EpisodeFileError,
    category_maps,
    episodes_by_scene,
    load_episodes,
    save_episodes,
)
from objnav.fileio import atomic_write_bytes, write_json
from objnav.task.goals import GOAL_REGION_VERSION, GoalIndex
from objnav.task.houses import load_cached_navgrid, navgrid_for, navgrid_path
from objnav.task import sampling
from objnav.task.split_stats import STATS_DIGITS, SplitStats, ValueSpread

DEFAULT_ROOT = DEFAULT_DATASET_ROOT
DATASET_FORMAT = "objnav-objectnav-dataset"
DATASET_VERSION = 2  # 2: cluttered, textured houses with goal shape variants (generator version 2)
MANIFEST = "manifest.json"
SCENES_DIR = "scenes"  # episode scene_ids are relative to root/scenes
SPLITS = tuple(split.value for split in DatasetSplit)
TRAIN_SEED_BASE, TRAIN_HOUSES, TRAIN_EPISODES_PER_HOUSE = 100_000, 25, 500
VAL_SEED_BASE, VAL_HOUSES, VAL_EPISODES_PER_HOUSE = 200_000, 5, 200
TEST_SEED_BASE, TEST_HOUSES, TEST_EPISODES_PER_HOUSE = 300_000, 5, 200
EPISODE_SEED = 7


class DatasetError(UserError, RuntimeError):
    """A dataset folder that does not match what was asked for."""


class UnknownSplitError(DatasetError, ValueError):
    """A split name the dataset does not have (a ValueError too, as callers catch it)."""


@dataclass(frozen=True)
class SplitSpec:
    """What one split holds: its houses (by generator seed) and episodes per house."""

    name: str
    house_seeds: tuple[int, ...]
    episodes_per_house: int
    episode_seed: int = EPISODE_SEED

    def house_name(self, seed: int) -> str:
        return f"house_{seed:06d}"

    def as_dict(self) -> dict[str, Any]:
        return {"house_seeds": list(self.house_seeds), "episodes_per_house": self.episodes_per_house,
                "episode_seed": self.episode_seed}


DEFAULT_SPLITS: dict[str, SplitSpec] = {
    "train": SplitSpec("train", tuple(range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + TRAIN_HOUSES)), TRAIN_EPISODES_PER_HOUSE),
    "val": SplitSpec("val", tuple(range(VAL_SEED_BASE, VAL_SEED_BASE + VAL_HOUSES)), VAL_EPISODES_PER_HOUSE),
    "test": SplitSpec("test", tuple(range(TEST_SEED_BASE, TEST_SEED_BASE + TEST_HOUSES)), TEST_EPISODES_PER_HOUSE),
}


def split_spec(split: str | SplitSpec) -> SplitSpec:
    """The :class:`SplitSpec` of a default split's name (a SplitSpec passes through)."""
    if isinstance(split, SplitSpec):
        return split
    if split not in DEFAULT_SPLITS:
        raise UnknownSplitError(f"unknown split '{split}' (the dataset's splits: {', '.join(SPLITS)}; your own scenes: "
                                "--scenes and --episodes, or a SplitSpec in Python)", field="split")
    return DEFAULT_SPLITS[split]


def scene_path(root: Path, split: str, house: str) -> Path:
    return Path(root) / SCENES_DIR / split / f"{house}.glb"


def split_file(root: Path, split: str) -> Path:
    return Path(root) / "episodes" / split / f"{split}{EPISODE_SUFFIX}"


def content_file(root: Path, split: str, house: str) -> Path:
    return Path(root) / "episodes" / split / CONTENT_DIR / f"{house}{EPISODE_SUFFIX}"


FINGERPRINT_SEED = 0
FINGERPRINT_HEX = 16


def _generator_version() -> str:
    """The generator's version plus a digest of one house it makes.

    The digest catches a change of the generator's output that forgot to bump
    ``GENERATOR_VERSION``, so a stale dataset is never silently reused (~0.1 s).
    """
    import hashlib

    from objnav.sim import house as house_mod

    scene = house_mod.generate_house(FINGERPRINT_SEED)
    digest = hashlib.sha256()
    for array in (scene.vertices, scene.faces, scene.face_colors, scene.face_semantic, scene.face_instance,
                  scene.face_texture):
        digest.update(array.tobytes())
    return f"{house_mod.GENERATOR_VERSION}-{digest.hexdigest()[:FINGERPRINT_HEX]}"


def _settings(sim_cfg: SimConfig, body: Embodiment) -> dict[str, Any]:
    """Everything besides the seeds that the files depend on (checked against the manifest)."""
    return {
        "generator_version": _generator_version(),
        "goal_region_version": GOAL_REGION_VERSION,
        "agent_radius_m": body.agent_radius_m,
        "agent_height_m": body.agent_height_m,
        "nav_cell_m": sim_cfg.nav_cell_m,
        "obstacle_min_height_m": body.obstacle_min_height_m,
        "camera_height_m": body.camera_height_m,
        "success_distance_m": body.success_distance_m,
        "min_geodesic_m": sampling.MIN_GEODESIC_M,
        "max_geodesic_m": sampling.MAX_GEODESIC_M,
        "ratio_threshold": sampling.RATIO_THRESHOLD,
        "straight_keep_prob": sampling.STRAIGHT_KEEP_PROB,
    }


def read_manifest(root: Path) -> dict[str, Any] | None:
    path = Path(root) / MANIFEST
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except ValueError as err:
        raise DatasetError(f"{path}: not valid JSON: {err}") from err
    if not isinstance(doc, dict) or doc.get("format") != DATASET_FORMAT:
        raise DatasetError(f"{path}: not an objnav dataset manifest (field 'format')")
    if doc.get("version") != DATASET_VERSION:  # stale data is refused everywhere, never reused
        raise DatasetError(f"{path}: field 'version' is {doc.get('version')!r}, this objnav reads dataset version "
                           f"{DATASET_VERSION} (data from an older generator); {rebuild_hint(Path(root))}")
    return doc


def rebuild_hint(root: Path) -> str:
    return f"delete {root} and run `objnav data build --root {root}`, or pick another --root"


def _check_compatible(root: Path, manifest: dict[str, Any] | None, spec: SplitSpec, settings: dict[str, Any]) -> None:
    if manifest is None:
        return
    where = Path(root) / MANIFEST
    if manifest.get("settings") != settings:
        raise DatasetError(f"{where}: built with other settings ({manifest.get('settings')}); {rebuild_hint(root)}")
    old = manifest.get("splits", {}).get(spec.name)
    if old is not None and {k: old.get(k) for k in spec.as_dict()} != spec.as_dict():
        raise DatasetError(f"{where}: split '{spec.name}' was built with other seeds/sizes; {rebuild_hint(root)}")


def refuse_foreign_folder(root: Path) -> None:
    """Never generate the built-in dataset into a folder that holds other data (a user's scenes)."""
    root = Path(root)
    if root.is_dir() and read_manifest(root) is None and any(root.iterdir()):
        raise DatasetError(f"{root}: holds other files and no objnav {MANIFEST}, so the built-in dataset is not "
                           "generated there; pick an empty or new --root, or use your own scenes with "
                           "--scenes DIR --episodes FILE")


def build_house(root: Path, spec: SplitSpec, seed: int, sim_cfg: SimConfig, body: Embodiment) -> list[Episode]:
    """Generate (or reuse) one house's scene files and write its episodes."""
    from objnav.sim.house import generate_house

    name = spec.house_name(seed)
    path = scene_path(root, spec.name, name)
    if not (path.is_file() and path.with_suffix(".json").is_file()):
        save_scene(generate_house(seed, name=name), path)
    # Work on the scene as read back from the file: exactly what the env will see.
    scene = load_scene(path)
    grid = navgrid_for(scene, path, sim_cfg, body)
    goals = GoalIndex(scene, grid, body.success_distance_m)
    rng = np.random.default_rng([spec.episode_seed, seed])
    episodes = sampling.sample_episodes(
        scene, grid, spec.episodes_per_house, rng, scene_id=f"{spec.name}/{name}.glb",
        goals=goals, camera_height_m=body.camera_height_m,
    )
    save_episodes(content_file(root, spec.name, name), episodes)
    return episodes


def _house_complete(root: Path, spec: SplitSpec, seed: int) -> bool:
    name = spec.house_name(seed)
    path = scene_path(root, spec.name, name)
    return all(p.is_file() for p in (path, path.with_suffix(".json"), navgrid_path(path),
                                     content_file(root, spec.name, name)))


def split_complete(root: Path, split: str | SplitSpec) -> bool:
    spec = split_spec(split)
    manifest = read_manifest(root)
    done = manifest is not None and spec.name in manifest.get("splits", {})
    return done and split_file(root, spec.name).is_file() and all(_house_complete(root, spec, s) for s in spec.house_seeds)


def build_dataset(
    root: Path | str = DEFAULT_ROOT,
    splits: Iterable[str | SplitSpec] = SPLITS,
    progress: bool = True,
    sim_cfg: SimConfig | None = None,
    body: Embodiment | None = None,
) -> dict[str, Any]:
    """Build whatever of ``splits`` is missing under ``root``; returns the manifest.

    Re-running is cheap (complete houses are skipped) and gives byte-identical files.
    """
    from tqdm import tqdm

    root = Path(root)
    refuse_foreign_folder(root)
    sim_cfg, body = sim_cfg or SimConfig(), body or Embodiment()
    settings = _settings(sim_cfg, body)
    specs = [split_spec(s) for s in splits]
    for spec in specs:
        manifest = read_manifest(root)
        _check_compatible(root, manifest, spec, settings)
        todo = [s for s in spec.house_seeds if not _house_complete(root, spec, s)]
        for seed in tqdm(todo, desc=f"objnav data {spec.name}", unit="house", disable=not progress or not todo):
            build_house(root, spec, seed, sim_cfg, body)
        # The split file lists no episodes (Habitat reads content/); write it after the houses.
        write_json(split_file(root, spec.name), {"episodes": [], "goals_by_category": {},
                                                 **category_maps()})
        count = sum(len(load_episodes(content_file(root, spec.name, spec.house_name(s)))) for s in spec.house_seeds)
        manifest = read_manifest(root) or {"format": DATASET_FORMAT, "version": DATASET_VERSION,
                                           "settings": settings, "splits": {}}
        manifest["splits"][spec.name] = {
            **spec.as_dict(),
            "houses": [spec.house_name(s) for s in spec.house_seeds],
            "episodes": count,
        }
        manifest["splits"] = {k: manifest["splits"][k] for k in sorted(manifest["splits"])}
        atomic_write_bytes(root / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode("utf-8"))
    return read_manifest(root) or {}


def ensure_dataset(
    root: Path | str = DEFAULT_ROOT, split: str | SplitSpec = "val", progress: bool = True,
    sim_cfg: SimConfig | None = None, body: Embodiment | None = None,
) -> Path:
    """Make sure ``split`` exists under ``root`` (building what is missing); returns its split file."""
    root = Path(root)
    # Checked even when complete: a dataset from another generator or settings is an error.
    settings = _settings(sim_cfg or SimConfig(), body or Embodiment())
    _check_compatible(root, read_manifest(root), split_spec(split), settings)
    if not split_complete(root, split):
        build_dataset(root, [split], progress=progress, sim_cfg=sim_cfg, body=body)
    return split_file(root, split_spec(split).name)


def load_split(root: Path | str, split: str | SplitSpec, check_navigable: bool = False,
               sim_cfg: SimConfig | None = None, body: Embodiment | None = None) -> list[Episode]:
    """All episodes of a built split (house by house); optionally check starts on the grids."""
    root = Path(root)
    spec = split_spec(split)
    path = split_file(root, spec.name)
    navgrids = None
    if check_navigable:
        sim_cfg, body = sim_cfg or SimConfig(), body or Embodiment()
        navgrids = {}
        for seed in spec.house_seeds:
            name = spec.house_name(seed)
            p = scene_path(root, spec.name, name)
            navgrids[f"{spec.name}/{name}.glb"] = navgrid_for(load_scene(p), p, sim_cfg, body)
    return load_episodes(path, navgrids)


def check_scene_files(root: Path | str, split: str | SplitSpec, episodes: Sequence[Episode],
                      sim_cfg: SimConfig, body: Embodiment) -> None:
    """Check what a run of ``episodes`` reads, before it writes anything: each house's scene
    file (a truncated or foreign ``.glb`` is a :class:`SceneFileError` naming it) and each
    start against the house's cached navigable grid (a start inside a wall or outside the
    house is an :class:`EpisodeFileError` naming the episode file, episode and field)."""
    from objnav.sim.glb import read_glb

    root, spec = Path(root), split_spec(split)
    for scene_id, eps in episodes_by_scene(episodes).items():
        path = root / SCENES_DIR / scene_id
        read_glb(path)
        grid = load_cached_navgrid(path, sim_cfg, body)
        if grid is None:  # no grid for these settings yet: the env checks each start at reset
            continue
        starts = np.array([ep.start_position[:2] for ep in eps], dtype=float)
        inside = grid.is_navigable(starts)
        if not inside.all():
            ep = eps[int(np.argmin(inside))]
            where = content_file(root, spec.name, PurePosixPath(scene_id).stem)
            raise EpisodeFileError(f"{where}: episode '{ep.episode_id}': field 'start_position' "
                                   f"{[round(v, 3) for v in ep.start_position]} is off the navigable area of "
                                   f"'{scene_id}' (inside a wall or furniture, or outside the house)",
                                   file=where, field="start_position")


def dataset_stats(root: Path | str = DEFAULT_ROOT, splits: Iterable[str] | None = None,
                  sim_cfg: SimConfig | None = None, body: Embodiment | None = None) -> dict[str, SplitStats]:
    """Numbers for the README table, per built split name (reads files only, builds nothing)."""
    from objnav.sim.categories import DISTRACTOR_CATEGORIES, GOAL_CATEGORIES

    root = Path(root)
    manifest = read_manifest(root)
    if manifest is None:
        raise DatasetError(f"{root / MANIFEST}: no dataset manifest (build the dataset first)")
    sim_cfg, body = sim_cfg or SimConfig(), body or Embodiment()
    out: dict[str, SplitStats] = {}
    for split in splits or list(manifest["splits"]):
        info = manifest["splits"].get(split)
        if info is None:
            raise DatasetError(f"{root / MANIFEST}: split '{split}' is not built")
        rooms, areas, per_room = [], [], []
        corners: dict[tuple[str, str], np.ndarray] = {}  # (scene id, category) -> footprint corners (K, 2)
        objects = {c: 0 for c in (*GOAL_CATEGORIES, *DISTRACTOR_CATEGORIES)}
        for house in info["houses"]:
            p = scene_path(root, split, house)
            side = json.loads(p.with_suffix(".json").read_text())
            rooms.append(len(side["rooms"]))
            in_room = {room["room_id"]: 0 for room in side["rooms"]}
            for obj in side["objects"]:
                objects[obj["category"]] = objects.get(obj["category"], 0) + 1
                (x0, y0, _), (x1, y1, _) = obj["bounds_min"], obj["bounds_max"]
                key = (f"{split}/{house}.glb", obj["category"])
                box = np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]])
                corners[key] = box if key not in corners else np.concatenate([corners[key], box])
                if obj.get("room_id") in in_room:
                    in_room[obj["room_id"]] += 1
            per_room += list(in_room.values())
            grid = (load_cached_navgrid(p, sim_cfg, body)
                    or navgrid_for(load_scene(p), p, sim_cfg, body, write_cache=False))
            areas.append(grid.area_m2)
        eps = load_episodes(split_file(root, split))
        per_cat = {c: sum(e.object_category == c for e in eps) for c in GOAL_CATEGORIES}
        geo = [e.geodesic_distance for e in eps]
        # How far the map must reach from a start (the agent starts at the map centre).
        reach = [float(np.linalg.norm(corners[(e.scene_id, e.object_category)] - e.start_position[:2], axis=1).max())
                 for e in eps]
        ratio = [e.geodesic_distance / e.euclidean_distance for e in eps if e.euclidean_distance > 0]
        out[split] = SplitStats(
            houses=len(info["houses"]),
            episodes=len(eps),
            rooms_per_house=ValueSpread.of(rooms),
            navigable_area_m2=ValueSpread.of(areas),
            objects_per_room=ValueSpread.of(per_room),
            goal_object_share=round(sum(objects[c] for c in GOAL_CATEGORIES) / max(sum(objects.values()), 1),
                                    STATS_DIGITS),
            objects_per_category=objects,
            episodes_per_category=per_cat,
            start_geodesic_m=ValueSpread.of(geo),
            max_start_to_target_m=round(max(reach, default=0.0), STATS_DIGITS),
            share_ratio_ge_1_05=round(float(np.mean([r >= sampling.RATIO_THRESHOLD for r in ratio])), STATS_DIGITS)
            if ratio else 0.0,
        )
    return out
