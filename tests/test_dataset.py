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
    assert stats.houses == 2 and stats.episodes == 8
    assert sum(stats.episodes_per_category.values()) == 8
    assert stats.navigable_area_m2.min > 10.0
    assert 1.5 <= stats.start_geodesic_m.min <= stats.start_geodesic_m.max <= 30.0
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
    assert stats.objects_per_room.mean == pytest.approx(np.mean(per_room), abs=1e-3)
    counts = stats.objects_per_category
    assert sum(counts.values()) == sum(len(sc.objects) for sc in scenes)
    assert counts["picture"] == sum(len(sc.objects_of("picture")) for sc in scenes)
    goals = sum(counts[c] for c in ("chair", "couch", "potted plant", "bed", "toilet", "tv"))
    assert stats.goal_object_share == pytest.approx(goals / sum(counts.values()), abs=1e-3)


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
    assert dataset_stats(root)["tiny"].max_start_to_target_m == pytest.approx(far, abs=1e-3)


REPO = Path(__file__).resolve().parents[1]
BUILT = REPO / "data" / "objnav_v2"  # the default dataset, where this checkout has built it
STATS_KEYS = ["houses", "episodes", "rooms_per_house", "navigable_area_m2", "objects_per_room", "goal_object_share",
              "objects_per_category", "episodes_per_category", "start_geodesic_m", "max_start_to_target_m",
              "share_ratio_ge_1_05"]  # the layout of `objnav data stats --json` before the stats were typed


def _old_summary(values: list[float]) -> dict[str, float]:
    """The spread as the stats gave it before :class:`ValueSpread` (the reference it must equal)."""
    a = np.asarray(values, dtype=np.float64)
    if len(a) == 0:
        return {"min": float("nan"), "median": float("nan"), "mean": float("nan"), "max": float("nan")}
    return {k: round(float(v), 3) for k, v in
            (("min", a.min()), ("median", np.median(a)), ("mean", a.mean()), ("max", a.max()))}


def test_stats_as_dict_keep_the_json_layout(root: Path) -> None:
    from typer.testing import CliRunner

    from objnav.cli import app
    from objnav.task.split_stats import ValueSpread

    rng = np.random.default_rng(0)
    for values in ([], [3.0], list(rng.uniform(0, 50, 17)), list(rng.integers(0, 9, 8).astype(float))):
        got, old = ValueSpread.of(values).as_dict(), _old_summary(values)
        assert list(got) == list(old) and json.dumps(got) == json.dumps(old)  # NaN for none, as before
    stats = dataset_stats(root)
    plain = stats["tiny"].as_dict()
    assert list(plain) == STATS_KEYS
    assert plain["start_geodesic_m"] == stats["tiny"].start_geodesic_m.as_dict()
    assert list(plain["objects_per_category"])[:6] == ["chair", "couch", "potted plant", "bed", "toilet", "tv"]
    printed = CliRunner().invoke(app, ["data", "stats", "--root", str(root), "--json"])
    assert printed.exit_code == 0 and json.loads(printed.output) == {"tiny": plain}


def _readme_dataset_rows() -> dict[str, dict[str, str]]:
    """The README's dataset tables as {row label: {split: cell}}."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    lines = text[text.index("Tables from `objnav data stats`:"):].splitlines()[2:]
    rows: dict[str, dict[str, str]] = {}
    header: list[str] = []
    for line in lines:
        if not line.startswith("|"):
            if rows and line.strip():
                break
            header = []
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if not header:
            header = cells[1:]
        elif not set(line) <= set("|-"):
            rows[cells[0]] = dict(zip(header, cells[1:]))
    return rows


@pytest.mark.skipif(not (BUILT / MANIFEST).is_file(), reason="the default dataset is not built in this checkout")
def test_the_readme_dataset_table_is_what_the_built_splits_give() -> None:
    from objnav.cli.data import dataset_table

    readme = _readme_dataset_rows()
    stats = dataset_stats(BUILT)
    table = dataset_table(stats)
    checked = 0
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if (not line.startswith("|") or set(line) <= set("|-")
                or cells[0] in ("", "non-goal objects (distractors, clutter)")):
            continue
        for split, cell in zip(stats, cells[1:]):
            assert readme[cells[0]][split] == cell, (cells[0], split)
            checked += 1
    assert checked >= 2 * 20  # both tables, every built split


def test_distractors_with_equal_counts_are_listed_by_name() -> None:
    """The table's distractor rows sort by count, then name: never by a set's hash order
    (which PYTHONHASHSEED changes from one process to the next)."""
    from objnav.cli.data import dataset_table
    from objnav.sim.categories import GOAL_CATEGORIES
    from objnav.task.split_stats import SplitStats, ValueSpread

    spread = ValueSpread(1.0, 1.0, 1.0, 1.0)
    counts = {**{c: 1 for c in GOAL_CATEGORIES}, "vase": 3, "sink": 5, "bench": 3, "appliance": 5, "rug": 4}
    split = SplitStats(1, 1, spread, spread, spread, 0.5, counts, {c: 1 for c in GOAL_CATEGORIES}, spread, 1.0, 0.5)
    rows = dataset_table({"val": split}).split("| non-goal objects")[1].splitlines()[2:]
    assert [r.split("|")[1].strip() for r in rows] == ["appliance", "sink", "rug", "bench", "vase"]
