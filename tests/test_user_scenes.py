"""Users' own scenes: any labelled glTF, a category map, the up axis, HM3D-Semantics, evaluation."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from objnav.train.config import load_config
from objnav.eval.harness import evaluate
from objnav.sim.category_map import CategoryMapError, load_category_map, shipped_maps
from objnav.sim.categories import CATEGORY_ID, GOAL_CATEGORIES, OTHER
from objnav.sim.glb import SceneFileError
from objnav.sim.gltf_io import load_scene
from objnav.sim.gltf_labels import UnknownCategoryWarning
from objnav.sim.hm3d import read_semantic_txt
from objnav.sim.scene_source import SceneSettings, find_scenes, load_any_scene
from objnav.task.episode_sampling import make_episodes
from objnav.task.episodes import load_episodes, save_episodes
from objnav.task.houses import build_navgrid
from user_scene_helpers import (CATEGORIES, CATEGORY_MAP_CSV, INSTANCES, SCENE, SCENE_ID, appearance, write_hm3d_scene,
                                write_labelled_glb)

STRUCTURE = [iid for iid, name, *_ in INSTANCES if name in ("floor", "ceiling", "wall")]


def _is_box(scene, iid: int, lo, hi) -> bool:
    """Whether instance ``iid`` is exactly the 12 triangles of the box lo..hi (world frame)."""
    tri = scene.vertices[scene.faces[scene.face_instance == iid]].astype(np.float64)
    return len(tri) == 12 and np.allclose(tri.min(axis=(0, 1)), lo, atol=1e-6) and \
        np.allclose(tri.max(axis=(0, 1)), hi, atol=1e-6)


def _map(tmp_path: Path):
    path = tmp_path / "names.csv"
    path.write_text(CATEGORY_MAP_CSV)
    return load_category_map(path)


def test_labelled_y_up_glb_with_id_zero_unknown_names_and_a_map(tmp_path: Path) -> None:
    glb = write_labelled_glb(tmp_path / "house.glb")
    with pytest.warns(UnknownCategoryWarning) as caught:
        scene = load_scene(glb, category_map=_map(tmp_path))
    assert len(caught) == 1 and "1 unknown categories ('piano')" in str(caught[0].message)
    # Objects keep their ids; the 8 structure nodes (id 0) and the id-less piano get fresh, distinct ids above them.
    assert [(o.instance_id, o.category) for o in scene.objects] == [
        (9, "chair"), (10, "chair"), (11, "bed"), (12, "tv"), (21, OTHER)]
    fresh = set(np.unique(scene.face_instance).tolist()) - {9, 10, 11, 12}
    assert fresh == set(range(13, 22))
    # glTF (x, y, z) -> world (x, -z, y): the bed box is where the test put it in world coordinates.
    _, _, _, lo, hi = INSTANCES[10]
    assert _is_box(scene, 11, lo, hi)
    bed = next(o for o in scene.objects if o.category == "bed")
    assert np.allclose(bed.bounds_min, lo, atol=1e-6) and np.allclose(bed.bounds_max, hi, atol=1e-6)
    assert scene.face_colors[scene.face_instance == 11][0].tolist() == list(appearance(11))
    # The sidecar is optional: the floor height comes from the 'floor' triangles (a 2 cm slab, median -1 cm).
    assert scene.floor_height == pytest.approx(-0.01, abs=1e-6)
    # Without the map, the dataset names are unknown too, listed in the one warning.
    with pytest.warns(UnknownCategoryWarning, match=r"3 unknown categories \('armchair', 'office chair', 'piano'\)"):
        plain = load_scene(glb)
    assert [o.category for o in plain.objects] == [OTHER, OTHER, "bed", "tv", OTHER]


def test_the_same_scene_z_up_gives_the_same_navigable_grid(tmp_path: Path) -> None:
    cfg = load_config("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        y_up = load_scene(write_labelled_glb(tmp_path / "y.glb", "y"))
        z_up = load_scene(write_labelled_glb(tmp_path / "z.glb", "z"))  # asset.extras.up_axis = "z"
        z_as_y = load_scene(tmp_path / "z.glb", up_axis="y")  # an explicit setting wins over the file
    np.testing.assert_array_equal(y_up.vertices, z_up.vertices)
    a, b = build_navgrid(y_up, cfg.sim, cfg.embodiment), build_navgrid(z_up, cfg.sim, cfg.embodiment)
    assert a.origin == b.origin and a.navigable.any()
    np.testing.assert_array_equal(a.navigable, b.navigable)
    assert not np.allclose(z_as_y.vertices, z_up.vertices)


def test_hm3d_layout_loads_with_the_right_instances_and_categories(tmp_path: Path) -> None:
    scenes = write_hm3d_scene(tmp_path)
    assert find_scenes(scenes) == [SCENE_ID]  # render + semantic glbs are one scene
    with pytest.warns(UnknownCategoryWarning, match="piano"):
        scene = load_any_scene(scenes / SCENE_ID, SceneSettings(), scenes)
    assert scene.name == SCENE and scene.metadata["format"] == "hm3d-semantics"
    for iid, name, region, lo, hi in INSTANCES:
        # Every box's faces decode to its own id (colours -> semantic.txt), with the hm3d map's category.
        assert _is_box(scene, iid, lo, hi), name
        assert set(scene.face_semantic[scene.face_instance == iid].tolist()) == {CATEGORY_ID[CATEGORIES[name]]}
    objects = {o.instance_id: (o.category, o.room_id) for o in scene.objects}
    assert objects == {9: ("chair", 1), 10: ("chair", 2), 11: ("bed", 2), 12: ("tv", 1), 13: (OTHER, 1)}
    # RGB from the render mesh's vertex colours (nearest face), not the id colours.
    assert scene.face_colors[scene.face_instance == 11][0].tolist() == list(appearance(11))
    # The dataset config says up +Z, front +Y: file coordinates are world coordinates.
    _, _, _, lo, hi = INSTANCES[10]
    bed = next(o for o in scene.objects if o.instance_id == 11)
    assert np.allclose(bed.bounds_min, lo) and np.allclose(bed.bounds_max, hi)


def test_hm3d_frame_defaults_to_z_up_and_a_setting_overrides_it(tmp_path: Path) -> None:
    scenes = write_hm3d_scene(tmp_path, dataset_config=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        z = load_any_scene(scenes / SCENE_ID, SceneSettings(), scenes)
        y = load_any_scene(scenes / SCENE_ID, SceneSettings(up_axis="y"), scenes)
    np.testing.assert_allclose(y.vertices, np.stack([z.vertices[:, 0], -z.vertices[:, 2], z.vertices[:, 1]], axis=1))


def test_semantic_table_and_category_map_errors_name_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "x.semantic.txt"
    bad.write_text("HM3D Semantic Annotations\n1,FF0000,\"wall\",0\n2,FF0000,\"chair\",1\n")
    with pytest.raises(SceneFileError, match=r"x\.semantic\.txt: line 3: colour FF0000 is also instance 1's"):
        read_semantic_txt(bad)
    bad.write_text("something else\n")
    with pytest.raises(SceneFileError, match="line 1: header"):
        read_semantic_txt(bad)
    assert read_semantic_txt(_table(tmp_path))[0].name == "chair, stacked"
    yaml_map = tmp_path / "m.yaml"
    yaml_map.write_text("stool: chair\ntv_monitor: tv\n")
    names = load_category_map(yaml_map)
    assert (names.category("Stool"), names.category("TV Monitor"), names.category("lamp"), names.category("piano")) == ("chair", "tv", "lamp", OTHER)
    yaml_map.write_text("stool: throne\n")
    with pytest.raises(CategoryMapError, match=r"m\.yaml: entry 'stool': 'stool' maps to 'throne'"):
        load_category_map(yaml_map)
    csv_map = tmp_path / "m.csv"
    csv_map.write_text("name,category\nstool,chair,extra\n")
    with pytest.raises(CategoryMapError, match=r"m\.csv: row 1: expected 2 columns"):
        load_category_map(csv_map)


def _table(tmp_path: Path) -> Path:
    path = tmp_path / "ok.semantic.txt"
    path.write_text('HM3D Semantic Annotations\n7,0A0B0C,"chair, stacked",3\n')
    return path


def test_shipped_maps_send_the_habitat_challenge_goals_to_ours() -> None:
    assert shipped_maps() == ["hm3d", "mp3d"]
    challenge = {"chair": "chair", "bed": "bed", "plant": "potted plant", "toilet": "toilet", "tv_monitor": "tv",
                 "sofa": "couch"}
    for name in ("hm3d", "mp3d"):
        names = load_category_map(name)
        assert {k: names.category(k) for k in challenge} == challenge, name
    mp3d = load_category_map("mp3d")
    others = ["table", "picture", "cabinet", "cushion", "chest_of_drawers", "sink", "stool", "towel", "shower",
              "bathtub", "counter", "fireplace", "gym_equipment", "seating", "clothes"]
    assert all(mp3d.category(c) not in GOAL_CATEGORIES for c in others)
    assert load_category_map("hm3d").category("office chair") == "chair"


def test_labelled_glb_evaluated_with_frontier_and_oracle(tmp_path: Path) -> None:
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    write_labelled_glb(scenes / "house.glb")
    (tmp_path / "names.csv").write_text(CATEGORY_MAP_CSV)
    settings = SceneSettings(category_map=str(tmp_path / "names.csv"))
    cfg = load_config("cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownCategoryWarning)
        episodes = make_episodes(scenes, 3, seed=1, sim_cfg=cfg.sim, settings=settings, body=cfg.embodiment)
        save_episodes(tmp_path / "eps.json.gz", episodes)
        assert {e.object_category for e in episodes} <= {"chair", "bed", "tv"} and len(episodes) == 3
        summaries = {agent: evaluate(agent, cfg, out_dir=tmp_path / agent, episodes=tmp_path / "eps.json.gz",
                                     scenes=scenes, scene_settings=settings, progress=False)
                     for agent in ("oracle", "frontier")}
    for agent, summary in summaries.items():
        assert summary.episodes == 3 and summary.success_region == {"view_points": 3}, agent
        assert summary.split == "eps" and summary.scenes is not None and summary.scenes["category_map"].endswith("names.csv")
    assert summaries["oracle"].success.mean == 1.0
    assert summaries["oracle"].spl.mean > 0.5
    assert 0.0 <= summaries["frontier"].success.mean <= 1.0
    assert [e.episode_id for e in load_episodes(tmp_path / "eps.json.gz")] == [e.episode_id for e in episodes]


def test_png_texture_gives_each_face_the_texel_under_its_centre(tmp_path: Path) -> None:
    import io

    from PIL import Image

    from gltf_helpers import FLOAT, GltfWriter

    texels = np.array([[[200, 30, 40], [10, 220, 30]], [[20, 40, 230], [250, 250, 10]]], dtype=np.uint8)
    png = io.BytesIO()
    Image.fromarray(texels).save(png, format="PNG")
    g = GltfWriter()
    start = len(g.blob)
    g.blob += png.getvalue()
    g.doc["bufferViews"].append({"buffer": 0, "byteOffset": start, "byteLength": len(png.getvalue())})
    g.doc["images"] = [{"bufferView": 0, "mimeType": "image/png"}]
    g.doc["textures"] = [{"source": 0}]
    g.doc["materials"].append({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}})
    # Two triangles of a floor quad; UVs put the first in texel (row 0, col 0), the second in (row 1, col 1).
    pos = [[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1], [0.5, 0, -0.5], [0.6, 0, -0.4]]
    uv = np.array([[0.1, 0.1], [0.2, 0.1], [0.1, 0.2], [0.8, 0.8], [0.9, 0.8], [0.8, 0.9]], np.float32)
    mesh = g.triangle_mesh(pos, [0, 1, 2, 3, 4, 5], {"category": "floor"}, material=0)
    g.doc["meshes"][mesh]["primitives"][0]["attributes"]["TEXCOORD_0"] = g.accessor(uv, FLOAT, "VEC2")
    g.node(name="floor", mesh=mesh)
    scene = load_scene(g.save(tmp_path / "textured.glb"))
    assert scene.face_colors.tolist() == [texels[0, 0].tolist(), texels[1, 1].tolist()]
