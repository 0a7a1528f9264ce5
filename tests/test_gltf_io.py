"""Scene files: exact glb round trips, labelled external meshes, and errors naming the file."""

from __future__ import annotations

import json
import re
import struct
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib
import pytest
import trimesh
from gltf_helpers import GltfWriter as _Gltf
from scenes_helpers import make_room_scene

from objnav.sim.categories import CATEGORIES
from objnav.sim.gltf_io import SceneFileError, linear_to_srgb, load_scene, save_scene, srgb_to_linear
from objnav.sim.navgrid import NavGrid
from objnav.sim.scene import Door, SceneBuilder

OBJECTS = [
    ("chair", (1.0, 1.0, 0.0), (1.5, 1.5, 0.9)),
    ("tv", (2.0, 5.8, 1.0), (3.0, 5.9, 1.6)),
    ("potted plant", (3.2, 0.2, 0.0), (3.6, 0.6, 1.1)),
]


def _scene():
    scene = make_room_scene(4.0, 6.0, objects=OBJECTS, name="test house")
    door = Door(center=(2.0, 6.05), width=0.9, axis="x", rooms=(0, 1))
    return replace(scene, doors=[door], metadata={"seed": 7, "palette": [[1, 2, 3]], "note": "é"})


def _triangles(scene) -> np.ndarray:
    """Order-free view of a scene: one sorted row per face (coordinates, colour, labels)."""
    rows = np.concatenate(
        [scene.vertices[scene.faces].reshape(-1, 9).astype(np.float64), scene.face_colors,
         scene.face_semantic[:, None], scene.face_instance[:, None]], axis=1)
    return rows[np.lexsort(rows.T[::-1])]


def test_round_trip_is_exact(tmp_path: Path) -> None:
    scene = _scene()
    save_scene(scene, tmp_path / "house.glb")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["house.glb", "house.json"]  # no temp files left
    back = load_scene(tmp_path / "house.glb")
    for name in ("vertices", "faces", "face_colors", "face_semantic", "face_instance"):
        assert np.array_equal(getattr(back, name), getattr(scene, name)), name
    assert back.vertices.dtype == np.float32
    assert back.objects == scene.objects and [o.room_id for o in back.objects] == [0, 0, 0]
    assert (back.rooms, back.doors, back.metadata) == (scene.rooms, scene.doors, scene.metadata)
    assert (back.name, back.floor_height) == ("test house", 0.0)
    side = json.loads((tmp_path / "house.json").read_text())
    assert side["instances"]["5"] == {"category": "wall", "node": "wall_5"}
    assert {o["category"] for o in side["objects"]} == {"chair", "tv", "potted plant"}


def test_colours_convert_exactly_and_many_colours_stay_compact(tmp_path: Path) -> None:
    every_byte = np.arange(256)
    assert np.array_equal(linear_to_srgb(srgb_to_linear(every_byte)), every_byte)
    assert srgb_to_linear(np.array([128]))[0] == pytest.approx(0.2158605, abs=1e-6)  # sRGB standard
    b = SceneBuilder("striped")
    iid = b.new_instance("cabinet")
    v = np.random.default_rng(0).normal(size=(120, 3))
    colors = np.array([(10, 20, 30) if i % 2 else (200, 100, 0) for i in range(40)])
    b.add(v, np.arange(120).reshape(40, 3), colors, iid)
    scene = b.build()
    save_scene(scene, tmp_path / "s.glb")
    back = load_scene(tmp_path / "s.glb")
    for name in ("vertices", "faces", "face_colors"):
        assert np.array_equal(getattr(back, name), getattr(scene, name)), name
    # 40 runs > MAX_COLOR_RUNS: one primitive in the commonest colour (for viewers), exact bytes aside
    doc = pygltflib.GLTF2().load(str(tmp_path / "s.glb"))
    assert len(doc.materials) == 1 and len(doc.meshes[0].primitives) == 1
    exact = doc.accessors[doc.meshes[0].extras["objnav_face_colors"]]
    assert (exact.count, exact.type, exact.componentType) == (40, "VEC3", 5121)
    # a few runs: one primitive and material per run, so every viewer shows the exact colours
    few = SceneBuilder("few")
    iid = few.new_instance("cabinet")
    few.add(v, np.arange(120).reshape(40, 3), np.repeat([(1, 2, 3), (4, 5, 6), (1, 2, 3)], [10, 10, 20], axis=0), iid)
    save_scene(few.build(), tmp_path / "few.glb")
    doc = pygltflib.GLTF2().load(str(tmp_path / "few.glb"))
    assert [p.material for p in doc.meshes[0].primitives] == [0, 1, 0] and len(doc.materials) == 2
    assert "objnav_face_colors" not in doc.meshes[0].extras
    assert np.array_equal(load_scene(tmp_path / "few.glb").face_colors, few.build().face_colors)


def test_other_readers_see_the_labels(tmp_path: Path) -> None:
    scene = _scene()
    save_scene(scene, tmp_path / "house.glb")
    loaded = trimesh.load(tmp_path / "house.glb")
    seen = {g.metadata["instance_id"]: g.metadata["category"] for g in loaded.geometry.values()}
    expected = {int(i): CATEGORIES[s] for i, s in zip(scene.face_instance, scene.face_semantic)}
    assert seen == expected
    doc = pygltflib.GLTF2().load(str(tmp_path / "house.glb"))
    chair = next(n for n in doc.nodes if n.extras.get("category") == "chair")
    assert chair.name == f"chair_{chair.extras['instance_id']}"
    # glTF is +Y up: the tv (world z 1.0-1.6) sits at glTF y 1.0-1.6, world y 5.8-5.9 at glTF z -5.9..-5.8
    tv = next(i for i, n in enumerate(doc.nodes) if n.extras.get("category") == "tv")
    acc = doc.accessors[doc.meshes[doc.nodes[tv].mesh].primitives[0].attributes.POSITION]
    assert np.allclose(acc.min, [2.0, 1.0, -5.9]) and np.allclose(acc.max, [3.0, 1.6, -5.8])


def _external(tmp_path: Path) -> Path:
    g = _Gltf()
    rgb = np.array([[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255]], np.uint8)
    chair_mesh = g.triangle_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    g.doc["meshes"][chair_mesh]["primitives"][0]["attributes"]["COLOR_0"] = g.accessor(rgb, 5121, "VEC4", normalized=True)
    g.doc["materials"].append({"pbrMetallicRoughness": {"baseColorFactor": [0.2158605, 0.0, 1.0, 1.0]}})
    bed_mesh = g.triangle_mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [0, 1, 2], {"category": "bed", "instance_id": 5}, material=0)
    chair = g.node(root=False, name="chair", mesh=chair_mesh, extras={"category": "chair"})
    g.node(name="group", translation=[1, 0, 0], rotation=[0, 0.70710678, 0, 0.70710678], children=[chair])
    g.node(name="bed", mesh=bed_mesh, matrix=[2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0, -0.5, 0, 1])
    g.node(name="empty")
    return g.save(tmp_path / "scan.glb")


def test_external_file_with_hierarchy_vertex_colours_and_no_sidecar(tmp_path: Path) -> None:
    scene = load_scene(_external(tmp_path))
    assert (scene.rooms, scene.doors, scene.name) == ([], [], "scan")
    # chair: rotated 90 deg about glTF +Y, moved 1 along x, then (x, y, z)_gltf -> (x, -z, y)
    chair = scene.instance_faces(6)
    assert np.allclose(scene.vertices[scene.faces[chair[0]]], [[1, 0, 0], [1, 1, 0], [1, 0, 1]], atol=1e-6)
    assert scene.face_colors[chair[0]].tolist() == [156, 156, 156]  # mean linear 1/3 -> sRGB 156
    bed = scene.instance_faces(5)
    assert np.allclose(scene.vertices[scene.faces[bed[0]]], [[0, 0, -0.5], [2, 0, -0.5], [0, -2, -0.5]])
    assert scene.face_colors[bed[0]].tolist() == [128, 0, 255]
    assert [(o.instance_id, o.category) for o in scene.objects] == [(5, "bed"), (6, "chair")]
    assert scene.floor_height == pytest.approx(-0.5)  # no floor label: the lowest vertex

    z_up = load_scene(tmp_path / "scan.glb", up_axis="z")  # the file's own coordinates
    assert np.allclose(z_up.vertices[z_up.faces[bed[0]]], [[0, -0.5, 0], [2, -0.5, 0], [0, -0.5, 2]])
    with pytest.raises(SceneFileError, match="up_axis"):
        load_scene(tmp_path / "scan.glb", up_axis="x")


def test_z_up_scan_gives_the_right_floor(tmp_path: Path) -> None:
    g = _Gltf()
    floor = g.triangle_mesh([[0, 0, 0], [3, 0, 0], [3, 2, 0], [0, 2, 0]], [0, 1, 2, 0, 2, 3], {"category": "floor"})
    g.node(name="floor", mesh=floor)
    path = g.save(tmp_path / "zup.glb")
    grid = NavGrid.from_scene(load_scene(path, up_axis="z"))
    assert abs(grid.area_m2 - (3 - 0.36) * (2 - 0.36)) <= 0.05 * 2 * (2.64 + 1.64)
    with pytest.raises(ValueError, match="no horizontal triangle"):  # read as Y-up it is a wall
        NavGrid.from_scene(load_scene(path))


def _raises(path: Path, pattern: str, *args: Any) -> None:
    with pytest.raises(SceneFileError) as err:
        load_scene(path, *args)
    msg = str(err.value)
    assert str(path) in msg and re.search(pattern, msg), msg


def _saved(tmp_path: Path) -> Path:
    path = tmp_path / "house.glb"
    save_scene(_scene(), path)
    return path


def test_broken_containers_are_named_errors(tmp_path: Path) -> None:
    assert issubclass(SceneFileError, ValueError)
    _raises(tmp_path / "nope.glb", "not found")
    good = _saved(tmp_path).read_bytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"PK\x03\x04" + good[4:])
    _raises(bad, "not a glTF binary")
    bad.write_bytes(good[:-10])
    _raises(bad, r"truncated.*declares %d bytes, the file has %d" % (len(good), len(good) - 10))
    json_len = struct.unpack_from("<I", good, 12)[0]
    bad.write_bytes(good[:12] + struct.pack("<I", len(good)) + good[16:])
    _raises(bad, "truncated: chunk 0 .*declares")
    junk = b"{not json" + b" " * (json_len - 9)
    bad.write_bytes(good[:20] + junk + good[20 + json_len:])
    _raises(bad, "invalid JSON chunk")


def test_bad_labels_and_accessors_are_named_errors(tmp_path: Path) -> None:
    def one_node(extras: Any, indices: Any = (0, 1, 2), count: int | None = None) -> Path:
        g = _Gltf()
        m = g.triangle_mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], list(indices))
        if count is not None:
            g.doc["accessors"][0]["count"] = count
        g.node(name="mystery", mesh=m, **({"extras": extras} if extras else {}))
        return g.save(tmp_path / "one.glb")

    _raises(one_node(None), r"no labels at all: no node or mesh carries a 'category'")
    _raises(one_node({"category": "chair", "instance_id": -1}), r"node 0 .*'instance_id' must be an integer >= 0")
    _raises(one_node({"category": ""}), r"node 0 .*'category' must be a non-empty string")
    _raises(one_node({"category": "chair"}, indices=(0, 1, 7)), r"node 0 .*accessor out of range: index 7 but only 3")
    _raises(one_node({"category": "chair"}, count=4), r"accessors\[0\].*out of range")


def test_bad_or_disagreeing_sidecars_are_named_errors(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    side_path = path.with_suffix(".json")
    good = json.loads(side_path.read_text())

    def with_sidecar(change: Any) -> None:
        doc = json.loads(json.dumps(good))
        change(doc)
        side_path.write_text(json.dumps(doc))

    side_path.write_text("{")
    with pytest.raises(SceneFileError, match=re.escape(str(side_path)) + ".*not valid JSON"):
        load_scene(path)
    cases = [
        (lambda d: d.pop("floor_height"), r"'sidecar\.floor_height' is missing"),
        (lambda d: d["rooms"][0].update(polygon=[[0, 0], [1]]), r"'rooms\[0\]\.polygon\[1\]' must be a list of 2 numbers"),
        (lambda d: d["objects"].pop(0), r"disagrees with house\.glb: glb object instance \d+ \('chair'\) is not in 'objects'"),
        (lambda d: d["instances"].update({"99": {"category": "bed", "node": "bed_99"}}), r"instance 99 \('bed_99'\) is missing from the glb"),
        (lambda d: d["instances"]["1"].update(category="wall"), r"instance 1 is 'floor' in the glb but 'wall' in the sidecar"),
        (lambda d: d["objects"][0].update(bounds_max=[9, 9, 9]), r"bounds differ"),
    ]
    for change, pattern in cases:
        with_sidecar(change)
        with pytest.raises(SceneFileError) as err:
            load_scene(path)
        assert str(side_path) in str(err.value) and re.search(pattern, str(err.value)), str(err.value)
    side_path.unlink()  # without the sidecar the glb alone still loads, layout-free
    alone = load_scene(path)
    assert alone.name == "test house" and alone.rooms == [] and len(alone.objects) == len(OBJECTS)


def test_saving_is_atomic_and_validates(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    before = (path.read_bytes(), path.with_suffix(".json").read_bytes())
    with pytest.raises(ValueError, match="not JSON-serialisable"):
        save_scene(replace(_scene(), metadata={"bad": object()}), path)
    assert (path.read_bytes(), path.with_suffix(".json").read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["house.glb", "house.json"]
    with pytest.raises(ValueError, match=r"\.glb"):
        save_scene(_scene(), tmp_path / "house.json")
    np_meta = replace(_scene(), metadata={"seed": np.int64(3), "size": np.array([1.5, 2.0])})
    save_scene(np_meta, path)
    assert load_scene(path).metadata == {"seed": 3, "size": [1.5, 2.0]}


def test_generated_house_round_trips_exactly(tmp_path: Path) -> None:
    from objnav.sim.house import generate_house

    scene = generate_house(0)
    save_scene(scene, tmp_path / "h.glb")
    back = load_scene(tmp_path / "h.glb")
    for name in ("vertices", "faces", "face_colors", "face_semantic", "face_instance"):
        assert np.array_equal(getattr(back, name), getattr(scene, name)), name
    assert (back.objects, back.rooms, back.doors, back.metadata) == (scene.objects, scene.rooms, scene.doors, scene.metadata)
    assert np.array_equal(NavGrid.from_scene(back).navigable, NavGrid.from_scene(scene).navigable)
