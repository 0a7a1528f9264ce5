"""The dataset builder on a tiny custom split: layout, determinism, reuse, stats, env use."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.task.dataset import (
    DEFAULT_SPLITS,
    MANIFEST,
    DatasetError,
    SplitSpec,
    build_dataset,
    dataset_stats,
    ensure_dataset,
    load_split,
    split_complete,
)
from objnav.task.env import ObjectNavEnv
from objnav.task.goals import GoalIndex
from objnav.task.houses import load_cached_navgrid
from objnav.sim.gltf_io import load_scene

TINY = SplitSpec("tiny", (900_001, 900_002), 4)
DATASET_SPLITS = [TINY]


def files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_layout_and_manifest(root: Path) -> None:
    names = set(files(root))
    for house in ("house_900001", "house_900002"):
        for suffix in (".glb", ".json", ".navgrid.npz"):
            assert f"scenes/tiny/{house}{suffix}" in names
        assert f"episodes/tiny/content/{house}.json.gz" in names
    assert {"episodes/tiny/tiny.json.gz", MANIFEST} <= names
    manifest = json.loads((root / MANIFEST).read_text())
    info = manifest["splits"]["tiny"]
    assert info["house_seeds"] == [900_001, 900_002] and info["episodes"] == 8
    assert manifest["settings"]["generator_version"] and manifest["settings"]["success_distance_m"] == 1.0
    assert split_complete(root, TINY)


def test_second_build_is_byte_identical(root: Path, tmp_path: Path) -> None:
    before = files(root)
    build_dataset(root, [TINY], progress=False)  # nothing missing: no change
    assert files(root) == before
    other = tmp_path / "again"
    build_dataset(other, [TINY], progress=False)  # from scratch elsewhere
    assert files(other) == before
    # A deleted file is rebuilt to the same bytes.
    (other / "episodes/tiny/content/house_900002.json.gz").unlink()
    (other / "scenes/tiny/house_900002.navgrid.npz").unlink()
    ensure_dataset(other, TINY, progress=False)
    assert files(other) == before


def test_episodes_are_valid_in_their_houses(root: Path) -> None:
    eps = load_split(root, TINY, check_navigable=True)
    assert len(eps) == 8
    for house in ("house_900001", "house_900002"):
        path = root / "scenes/tiny" / f"{house}.glb"
        scene, grid = load_scene(path), load_cached_navgrid(path, SimConfig(), Embodiment())
        assert grid is not None
        goals = GoalIndex(scene, grid)
        for e in (e for e in eps if e.scene_id == f"tiny/{house}.glb"):
            assert scene.objects_of(e.object_category), e.episode_id
            assert math.isfinite(e.geodesic_distance) and 1.5 <= e.geodesic_distance <= 30.0
            assert goals.region(e.object_category).distance(*e.start_position[:2]) == pytest.approx(
                e.geodesic_distance, abs=1e-5)


def test_stats_and_env_on_the_split(root: Path) -> None:
    stats = dataset_stats(root)["tiny"]
    assert stats["houses"] == 2 and stats["episodes"] == 8
    assert sum(stats["episodes_per_category"].values()) == 8
    assert stats["navigable_area_m2"]["min"] > 10.0
    assert 1.5 <= stats["start_geodesic_m"]["min"] <= stats["start_geodesic_m"]["max"] <= 30.0
    env = ObjectNavEnv(load_split(root, TINY), root / "scenes", sim_cfg=SimConfig(width=16, height=12))
    obs, info = env.reset(options={"episode_index": 5})
    assert info["start_distance"] == pytest.approx(load_split(root, TINY)[5].geodesic_distance, abs=1e-5)
    assert obs["depth"].shape == (12, 16, 1) and np.isfinite(obs["depth"]).all()


def test_incompatible_rebuild_is_refused(root: Path) -> None:
    changed = SplitSpec("tiny", (900_001, 900_003), 4)
    with pytest.raises(DatasetError, match="tiny.*other seeds"):
        build_dataset(root, [changed], progress=False)


def test_default_splits_are_disjoint_and_sized() -> None:
    seeds = [set(DEFAULT_SPLITS[s].house_seeds) for s in ("train", "val", "test")]
    assert not (seeds[0] & seeds[1]) and not (seeds[0] & seeds[2]) and not (seeds[1] & seeds[2])
    assert len(seeds[0]) >= 25
    assert len(seeds[1]) * DEFAULT_SPLITS["val"].episodes_per_house == 1000
    with pytest.raises(ValueError, match="unknown split"):
        ensure_dataset(Path("nowhere"), "valid")


def test_stale_v1_dataset_is_refused_with_what_to_run(root: Path, tmp_path: Path) -> None:
    stale = tmp_path / "old"
    stale.mkdir()
    manifest = json.loads((root / MANIFEST).read_text())
    manifest["version"] = 1
    (stale / MANIFEST).write_text(json.dumps(manifest))
    message = rf"{stale / MANIFEST}.*'version' is 1.*objnav data build --root {stale}"
    with pytest.raises(DatasetError, match=message):
        ensure_dataset(stale, TINY, progress=False)
    with pytest.raises(DatasetError, match=message):
        build_dataset(stale, [TINY], progress=False)
    with pytest.raises(DatasetError, match=message):
        dataset_stats(stale)
    assert sorted(p.name for p in stale.iterdir()) == [MANIFEST]  # nothing written over stale data


def test_stats_count_objects_per_room_and_distractors(root: Path) -> None:
    stats = dataset_stats(root)["tiny"]
    scenes = [load_scene(root / "scenes/tiny" / f"house_{s}.glb") for s in (900_001, 900_002)]
    per_room = [sum(o.room_id == r.room_id for o in sc.objects) for sc in scenes for r in sc.rooms]
    assert stats["objects_per_room"]["mean"] == pytest.approx(np.mean(per_room), abs=1e-3)
    counts = stats["objects_per_category"]
    assert sum(counts.values()) == sum(len(sc.objects) for sc in scenes)
    assert counts["picture"] == sum(len(sc.objects_of("picture")) for sc in scenes)
    goals = sum(counts[c] for c in ("chair", "couch", "potted plant", "bed", "toilet", "tv"))
    assert stats["goal_object_share"] == pytest.approx(goals / sum(counts.values()), abs=1e-3)


def test_stats_give_the_farthest_target_corner_from_a_start(root: Path) -> None:
    """What sizes the global map: max over episodes and target instances of start-to-corner distance."""
    eps = load_split(root, TINY)
    scenes = {f"tiny/house_{s}.glb": load_scene(root / "scenes/tiny" / f"house_{s}.glb") for s in (900_001, 900_002)}
    far = 0.0
    for e in eps:
        for o in scenes[e.scene_id].objects_of(e.object_category):
            for x in (o.bounds_min[0], o.bounds_max[0]):
                for y in (o.bounds_min[1], o.bounds_max[1]):
                    far = max(far, math.hypot(x - e.start_position[0], y - e.start_position[1]))
    assert dataset_stats(root)["tiny"]["max_start_to_target_m"] == pytest.approx(far, abs=1e-3)
