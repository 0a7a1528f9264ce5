"""Scenes as users bring them: a labelled glTF file, and a tiny HM3D-Semantics scene with
ObjectNav v2 episodes written in exactly the release layout.

:func:`write_labelled_glb` writes the two rooms below as a plain glTF file, one node per
instance with its label in the node's extras the way labelled scans do it: structure
with ``instance_id`` 0, dataset names (``armchair``, ``office chair``, ``piano``) rather
than objnav's, +Y up (glTF) or +Z up with ``asset.extras.up_axis``.

Layout under ``root`` (as habitat-sim's DATASETS.md and HM3D ObjectNav v2 lay them out)::

    scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json   up +Z, front +Y
    scene_datasets/hm3d/val/00800-TESTscene/TESTscene.basis.glb           render mesh (vertex colours)
    scene_datasets/hm3d/val/00800-TESTscene/TESTscene.semantic.glb        colours encode instances
    scene_datasets/hm3d/val/00800-TESTscene/TESTscene.semantic.txt        id, hex colour, name, region
    objectnav_hm3d_v2/val/val.json.gz  and  content/TESTscene.json.gz

Two rooms (x in [0, 4] and [4.1, 8], y in [0, 5], a 1 m door in the wall between them at
y in [2, 3]), Z up in the file as in HM3D. Numbers a test expects follow from ``INSTANCES``.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

from gltf_helpers import GltfWriter
from objnav.sim.glb import srgb_to_linear
from scenes_helpers import box_mesh

SCENE = "TESTscene"
SCENE_FOLDER = "00800-TESTscene"
SCENE_ID = f"hm3d/val/{SCENE_FOLDER}/{SCENE}.basis.glb"  # relative to scene_datasets/, as in HM3D v2
H = 2.5
# id, name in semantic.txt, region, (lo, hi) box corners (Z up); floor/ceiling are thin slabs.
INSTANCES: list[tuple[int, str, int, tuple[float, float, float], tuple[float, float, float]]] = [
    (1, "floor", 1, (-0.1, -0.1, -0.02), (8.1, 5.1, 0.0)),
    (2, "ceiling", 1, (-0.1, -0.1, H), (8.1, 5.1, H + 0.02)),
    (3, "wall", 1, (-0.1, -0.1, 0.0), (8.1, 0.0, H)),
    (4, "wall", 1, (-0.1, 5.0, 0.0), (8.1, 5.1, H)),
    (5, "wall", 1, (-0.1, 0.0, 0.0), (0.0, 5.0, H)),
    (6, "wall", 2, (8.0, 0.0, 0.0), (8.1, 5.0, H)),
    (7, "wall", 1, (4.0, 0.0, 0.0), (4.1, 2.0, H)),
    (8, "wall", 1, (4.0, 3.0, 0.0), (4.1, 5.0, H)),
    (9, "armchair", 1, (0.5, 0.5, 0.0), (1.1, 1.1, 0.9)),
    (10, "office chair", 2, (7.0, 4.0, 0.0), (7.5, 4.5, 0.9)),
    (11, "bed", 2, (5.5, 0.5, 0.0), (7.5, 2.5, 0.6)),
    (12, "tv", 1, (1.5, 4.9, 1.0), (2.7, 5.0, 1.7)),
    (13, "piano", 1, (2.5, 0.2, 0.0), (3.8, 0.8, 1.1)),
]
CATEGORIES = {"floor": "floor", "ceiling": "ceiling", "wall": "wall", "armchair": "chair",
              "office chair": "chair", "bed": "bed", "tv": "tv", "piano": "other"}
HM3D_TASK_IDS = {"chair": 0, "bed": 1, "plant": 2, "toilet": 3, "tv_monitor": 4, "sofa": 5}


def instance_color(iid: int) -> tuple[int, int, int]:
    """The sRGB bytes that encode instance ``iid`` (distinct for every id here)."""
    return ((iid * 67) % 256, (iid * 131 + 17) % 256, (iid * 29 + 101) % 256)


def appearance(iid: int) -> tuple[int, int, int]:
    """The render mesh's colour of instance ``iid``."""
    return (120 + 9 * iid, 100 + 5 * iid, 80 + 3 * iid)


def _soup() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unshared-vertex triangles of every instance (as HM3D's semantic meshes store them)."""
    verts, faces, ids = [], [], []
    for iid, _, _, lo, hi in INSTANCES:
        v, f = box_mesh(lo, hi)
        tri = v[f].reshape(-1, 3)
        base = sum(len(x) for x in verts)
        verts.append(tri)
        faces.append(np.arange(len(tri)).reshape(-1, 3) + base)
        ids.append(np.full(len(tri), iid))
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(ids)


def _glb(path: Path, colors_srgb: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> None:
    g = GltfWriter()
    lin = srgb_to_linear(colors_srgb.astype(np.uint8))
    mesh = g.triangle_mesh(verts, faces.reshape(-1), colors=lin)
    g.node(name="mesh", mesh=mesh)
    g.save(path)


def write_hm3d_scene(root: Path, dataset_config: bool = True) -> Path:
    """Write the scene under ``root/scene_datasets``; returns that scenes folder."""
    scenes = root / "scene_datasets"
    folder = scenes / "hm3d" / "val" / SCENE_FOLDER
    folder.mkdir(parents=True)
    if dataset_config:
        cfg = {"stages": {"default_attributes": {"up": [0, 0, 1], "front": [0, 1, 0], "origin": [0, 0, 0]},
                          "paths": {".glb": ["*/*.basis.glb"]}}}
        (scenes / "hm3d" / "hm3d_annotated_basis.scene_dataset_config.json").write_text(json.dumps(cfg))
    verts, faces, ids = _soup()
    _glb(folder / f"{SCENE}.semantic.glb", np.array([instance_color(i) for i in ids]), verts, faces)
    _glb(folder / f"{SCENE}.basis.glb", np.array([appearance(i) for i in ids]), verts, faces)
    lines = ["HM3D Semantic Annotations"]
    lines += [f'{iid},{"%02X%02X%02X" % instance_color(iid)},"{name}",{region}' for iid, name, region, _, _ in INSTANCES]
    (folder / f"{SCENE}.semantic.txt").write_text("\n".join(lines) + "\n")
    return scenes


def habitat_position(x: float, y: float, z: float = 0.0) -> list[float]:
    """Habitat's world (x, z, -y) of our (x, y, z)."""
    return [x, z, -y]


def write_objectnav_v2(root: Path, episodes: list[dict], goals: dict[str, list[dict]]) -> Path:
    """HM3D ObjectNav v2's split layout; returns the split file ``val/val.json.gz``."""
    split = root / "objectnav_hm3d_v2" / "val"
    (split / "content").mkdir(parents=True)
    maps = {"category_to_task_category_id": HM3D_TASK_IDS,
            "category_to_scene_annotation_category_id": {k: v + 1 for k, v in HM3D_TASK_IDS.items()}}
    with gzip.open(split / "val.json.gz", "wt") as f:
        json.dump({"episodes": [], **maps}, f)
    with gzip.open(split / "content" / f"{SCENE}.json.gz", "wt") as f:
        json.dump({"episodes": episodes, "goals_by_category": goals, **maps}, f)
    return split / "val.json.gz"


def chair_episodes() -> tuple[list[dict], dict[str, list[dict]]]:
    """Two episodes: a chair and a tv_monitor goal, one without ``info`` (optional in Habitat)."""
    eps = [
        {"episode_id": "0", "scene_id": SCENE_ID, "start_position": habitat_position(2.0, 2.5),
         "start_rotation": [0.0, 0.0, 0.0, 1.0], "object_category": "chair",
         "info": {"geodesic_distance": 1.0, "euclidean_distance": 1.0, "closest_goal_object_id": 9}},
        {"episode_id": "1", "scene_id": SCENE_ID, "start_position": habitat_position(6.0, 3.5),
         "start_rotation": [0.0, 0.7071068, 0.0, 0.7071068], "object_category": "tv_monitor"},
    ]
    key = f"{SCENE}.basis.glb"
    goals = {
        f"{key}_chair": [
            {"object_id": 9, "object_category": "chair", "position": habitat_position(0.8, 0.8, 0.45),
             "view_points": [{"agent_state": {"position": habitat_position(x, y), "rotation": [0, 0, 0, 1]},
                              "iou": 0.5} for x in (1.3, 1.4, 1.5, 1.6) for y in (1.3, 1.4, 1.5, 1.6)]},
            {"object_id": 10, "object_category": "chair", "position": habitat_position(7.25, 4.25, 0.45),
             "view_points": []},
        ],
        f"{key}_tv_monitor": [
            {"object_id": 12, "object_category": "tv_monitor", "position": habitat_position(2.1, 4.95, 1.35)},
        ],
    }
    return eps, goals


def write_labelled_glb(path: Path, up_axis: str = "y") -> Path:
    """The two rooms as one labelled glTF file, structure with instance id 0 (see the module docstring)."""
    g = GltfWriter()
    if up_axis == "z":
        g.doc["asset"]["extras"] = {"up_axis": "z"}
    for iid, name, _, lo, hi in INSTANCES:
        v, f = box_mesh(lo, hi)
        if up_axis == "y":  # world (x, y, z) -> glTF (x, z, -y)
            v = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)
        structure = name in ("floor", "ceiling", "wall")
        extras = {"category": name, "instance_id": 0 if structure else iid}
        if name == "piano":
            extras.pop("instance_id")  # a missing id is fine too
        mesh = g.triangle_mesh(v, f.reshape(-1), colors=np.tile(srgb_to_linear(np.array(appearance(iid), np.uint8)), (8, 1)))
        g.node(name=f"{name}_{iid}", mesh=mesh, extras=extras)
    return g.save(path)


CATEGORY_MAP_CSV = "name,category\narmchair,chair\noffice chair,chair\n"
