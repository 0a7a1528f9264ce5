"""Scenes as glTF 2.0 binary (.glb) plus a JSON sidecar, and labelled external meshes.

File layout written by :func:`save_scene`:

- one glTF node (and one mesh) per instance, objects and structure alike, named like
  ``chair_12``; the labels ``{"category": ..., "instance_id": ...}`` sit in the node's
  ``extras`` *and* the mesh's ``extras`` (``trimesh.load`` keeps only the latter);
- flat per-face colours as materials (``baseColorFactor``, linear as glTF requires; our
  colours are sRGB bytes and convert back exactly), one per distinct colour. A mesh has
  one primitive per run of equally coloured faces, so face order survives and any viewer
  shows the exact colours. An instance with more than :data:`MAX_COLOR_RUNS` runs (e.g.
  per-face jitter) gets one primitive in its commonest colour plus the exact per-face
  bytes in an accessor named by the mesh extras' ``objnav_face_colors`` (read here,
  ignored by other readers). Vertices are shared, never duplicated;
- positions in glTF's +Y-up frame: world (x, y, z) -> glTF (x, z, -y);
- the sidecar ``<name>.json`` holds the layout (rooms, doors, floor height, objects with
  bounds and room ids, metadata) and the instance -> category table.

:func:`load_scene` reads any glTF 2.0 binary whose nodes or meshes carry a category
label (:mod:`objnav.sim.gltf_labels`: ``category``, or ``class``/``label``, in node or mesh
extras; a mesh without one takes its nearest labelled ancestor's): node transforms through
the hierarchy, indexed or plain triangle lists, strips and fans, ``COLOR_0`` times
``baseColorFactor`` times the base-colour texture at each face's centroid (PNG/JPEG,
:mod:`objnav.sim.gltf_textures`). Points and lines are ignored. Names go through a category map
(:mod:`objnav.sim.category_map`); unknown ones and unlabelled meshes become ``other``
obstacles, with one warning listing them. Instance id 0 (structure, in most labelled
scans) and missing ids get fresh ids, one per labelled node. The up axis comes from
:func:`objnav.sim.scene_frame.scene_frame`. Without a sidecar, the floor height is the
median height of the ``floor`` triangles (else the lowest vertex) and objects come from
the labels. Round trips of files written here are exact (float32 geometry, colours,
labels, layout) for scenes whose instances each own a contiguous block of faces and of
vertices, as :class:`~objnav.sim.scene.SceneBuilder` makes them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from objnav.fileio import atomic_write_bytes
from objnav.sim.categories import category_id
from objnav.sim.category_map import IDENTITY, CategoryNameMap
from objnav.sim.glb import Glb, SceneFileError, linear_to_srgb, read_glb, srgb_to_linear, walk_nodes, write_glb
from objnav.sim.gltf_labels import NodeLabels, assign_ids, node_labels, warn_unknown
from objnav.sim.gltf_textures import texture_face_linear
from objnav.sim.gltf_write import FACE_COLORS_KEY, FACE_TEXTURES_KEY, MAX_COLOR_RUNS, MODE_TRIANGLES, node_name, scene_to_gltf
from objnav.sim.scene import Scene, objects_from_faces
from objnav.sim.scene_frame import FrameError, SceneFrame, scene_frame
from objnav.sim.sidecar import read_sidecar, sidecar_dict

__all__ = ["SceneFileError", "save_scene", "load_scene", "srgb_to_linear", "linear_to_srgb", "node_name", "MAX_COLOR_RUNS"]

DEFAULT_GREY = (128, 128, 128)
MODE_STRIP, MODE_FAN = 5, 6


def save_scene(scene: Scene, path: Path) -> None:
    """Write ``path`` (.glb) and its sidecar ``path.with_suffix('.json')``, each atomically."""
    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise ValueError(f"{path}: scene files must end in .glb (the sidecar takes .json)")
    doc, blob, table = scene_to_gltf(scene)
    try:
        side = sidecar_dict(scene, path.name, table)
        side_bytes = json.dumps(side, indent=1, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as e:
        raise ValueError(f"scene '{scene.name}': metadata or layout is not JSON-serialisable: {e}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, write_glb(doc, blob))
    atomic_write_bytes(path.with_suffix(".json"), side_bytes)


# ----------------------------------------------------------------------------- reading


@dataclass
class _Part:
    node: int
    name: str
    labels: NodeLabels
    vertices: np.ndarray  # (V, 3) float32, world frame
    faces: np.ndarray  # (F, 3) int32
    colors: np.ndarray  # (F, 3) uint8
    textures: np.ndarray  # (F,) uint8 texture ids (0 = plain)


def primitive_faces(glb: Glb, prim: dict[str, Any], nverts: int, where: str) -> np.ndarray:
    mode = prim.get("mode", MODE_TRIANGLES)
    if "indices" in prim:
        idx = glb.accessor(prim["indices"], f"{where} indices").reshape(-1).astype(np.int64)
    else:
        idx = np.arange(nverts, dtype=np.int64)
    if len(idx) and (idx.min() < 0 or idx.max() >= nverts):
        raise glb.error(f"{where}: accessor out of range: index {int(idx.max())} but only {nverts} vertices")
    if mode == MODE_TRIANGLES:
        if len(idx) % 3:
            raise glb.error(f"{where}: {len(idx)} indices is not a whole number of triangles")
        return idx.reshape(-1, 3)
    if len(idx) < 3:
        return np.zeros((0, 3), dtype=np.int64)
    k = np.arange(len(idx) - 2)
    if mode == MODE_STRIP:
        odd = k % 2 == 1
        tri = np.stack([np.where(odd, idx[k + 1], idx[k]), np.where(odd, idx[k], idx[k + 1]), idx[k + 2]], axis=1)
    else:
        tri = np.stack([np.full_like(k, idx[0]), idx[k + 1], idx[k + 2]], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]


def _primitive_colors(glb: Glb, prim: dict[str, Any], faces: np.ndarray, nverts: int, where: str) -> np.ndarray:
    factor, texture = None, None
    if "material" in prim:
        mat = glb.item("materials", prim["material"], where)
        texture = texture_face_linear(glb, prim, mat, faces, where)
        bcf = mat.get("pbrMetallicRoughness", {}).get("baseColorFactor")
        if bcf is not None:
            if not (isinstance(bcf, list) and len(bcf) == 4 and all(isinstance(v, (int, float)) for v in bcf)):
                raise glb.error(f"materials[{prim['material']}]: baseColorFactor must be 4 numbers, got {bcf!r}")
            factor = np.asarray(bcf[:3], dtype=np.float64)
    if "COLOR_0" in prim["attributes"]:
        vcol = glb.accessor(prim["attributes"]["COLOR_0"], f"{where} COLOR_0")
        if len(vcol) != nverts or vcol.shape[1] not in (3, 4):
            raise glb.error(f"{where}: COLOR_0 has {len(vcol)} x {vcol.shape[1]} values for {nverts} vertices")
        if vcol.dtype.kind in "iu":
            vcol = vcol / float(np.iinfo(vcol.dtype).max)
        lin = vcol[:, :3].astype(np.float64)[faces].mean(axis=1)
        lin = lin if texture is None else lin * texture
        return linear_to_srgb(lin * (1.0 if factor is None else factor))
    if texture is not None:
        return linear_to_srgb(texture * (1.0 if factor is None else factor))
    if factor is not None:
        return np.broadcast_to(linear_to_srgb(factor), (len(faces), 3)).copy()
    return np.broadcast_to(np.array(DEFAULT_GREY, dtype=np.uint8), (len(faces), 3)).copy()


def _to_world(vertices: np.ndarray, matrix: np.ndarray, frame: SceneFrame) -> np.ndarray:
    v = vertices.astype(np.float64)
    if not np.array_equal(matrix, np.eye(4)):
        v = v @ matrix[:3, :3].T + matrix[:3, 3]
    return frame.apply(v).astype(np.float32)


def _face_bytes(glb: Glb, mesh: dict[str, Any], key: str, shape: tuple[int, ...], where: str) -> np.ndarray | None:
    """Per-face bytes written by :func:`save_scene` under mesh extras ``key`` (colours, texture ids)."""
    extras = mesh.get("extras")
    if not isinstance(extras, dict) or key not in extras:
        return None
    values = glb.accessor(extras[key], f"{where} extras.{key}")
    if values.ndim == 2 and values.shape[1] == 1 and len(shape) == 1:
        values = values[:, 0]
    if values.dtype != np.uint8 or values.shape != shape:
        raise glb.error(f"{where}: extras.{key} must be {' x '.join(map(str, shape))} bytes, "
                        f"got {values.shape} {values.dtype}")
    return values


def _read_parts(glb: Glb, frame: SceneFrame, names: CategoryNameMap) -> list[_Part]:
    parts = []
    labelled = node_labels(glb, names)
    for i, matrix in walk_nodes(glb):
        node = glb.doc["nodes"][i]
        if "mesh" not in node:
            continue
        where = f"node {i} ('{node.get('name', '')}') mesh {node['mesh']}"
        mesh = glb.item("meshes", node["mesh"], f"node {i}")
        labels = labelled(i)
        mirrored = np.linalg.det(matrix[:3, :3]) < 0
        verts, faces, colors = [], [], []
        offset_of: dict[int, int] = {}  # primitives sharing a POSITION accessor share vertices
        count = 0
        for p, prim in enumerate(mesh.get("primitives", [])):
            pwhere = f"{where} primitive {p}"
            if prim.get("mode", MODE_TRIANGLES) not in (MODE_TRIANGLES, MODE_STRIP, MODE_FAN):
                continue
            a_pos = prim.get("attributes", {}).get("POSITION")
            if a_pos is None:
                raise glb.error(f"{pwhere} has no POSITION attribute")
            pos = glb.accessor(a_pos, f"{pwhere} POSITION")
            if pos.shape[1] != 3 or pos.dtype.kind != "f":
                raise glb.error(f"{pwhere}: POSITION must be float VEC3")
            if not np.isfinite(pos).all():
                raise glb.error(f"{pwhere}: POSITION holds non-finite values")
            tri = primitive_faces(glb, prim, len(pos), pwhere)
            colors.append(_primitive_colors(glb, prim, tri, len(pos), pwhere))
            if a_pos not in offset_of:
                offset_of[a_pos] = count
                verts.append(_to_world(pos, matrix, frame))
                count += len(pos)
            faces.append((tri[:, [0, 2, 1]] if mirrored else tri) + offset_of[a_pos])
        if not verts:
            continue
        face_arr = np.concatenate(faces).astype(np.int32)
        exact = _face_bytes(glb, mesh, FACE_COLORS_KEY, (len(face_arr), 3), where)
        textures = _face_bytes(glb, mesh, FACE_TEXTURES_KEY, (len(face_arr),), where)
        parts.append(_Part(i, str(node.get("name", f"node_{i}")), labels, np.concatenate(verts), face_arr,
                           np.concatenate(colors) if exact is None else exact,
                           np.zeros(len(face_arr), np.uint8) if textures is None else textures))
    return parts


def estimate_floor_height(vertices: np.ndarray, faces: np.ndarray, semantic: np.ndarray) -> float:
    """Median height of the 'floor' triangles, else the lowest vertex (external scans)."""
    floor = faces[semantic == category_id("floor")]
    if len(floor):
        return float(np.median(vertices[floor.reshape(-1), 2]))
    return float(vertices[:, 2].min())


def load_scene(path: Path, up_axis: str | SceneFrame | None = None,
               category_map: CategoryNameMap | None = None, scenes_dir: Path | None = None) -> Scene:
    """Read a labelled glb (and its sidecar when present) into a Z-up :class:`Scene`.

    ``up_axis``: "y" (glTF), "z" (Z-up scans), a :class:`SceneFrame`, or None/"auto" to
    take it from a dataset config, the file's ``asset.extras.up_axis`` or glTF's default
    (:func:`~objnav.sim.scene_frame.scene_frame`; ``scenes_dir`` bounds the config search).
    ``category_map`` turns the file's names into objnav's. Without a sidecar, rooms and
    doors are empty and objects come from the labels.
    """
    path = Path(path)
    glb = read_glb(path)
    try:
        frame = scene_frame(path, glb.doc, up_axis, scenes_dir)
    except FrameError as err:
        raise SceneFileError(str(err)) from None
    parts = _read_parts(glb, frame, category_map or IDENTITY)
    if not parts or sum(len(p.faces) for p in parts) == 0:
        raise glb.error("no labelled triangles (no node with a mesh reached from the scene)")
    if not any(p.labels.raw_category is not None for p in parts):
        raise glb.error("no labels at all: no node or mesh carries a 'category' in its extras "
                        "(objnav needs at least the goal objects labelled)")
    ids = assign_ids(glb, [(p.node, p.name, p.labels) for p in parts])
    warn_unknown(path, [p.labels for p in parts])
    instance_category = {iid: cat for iid, cat in ids.values()}
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    vertices = np.concatenate([p.vertices for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets)])
    inst = np.concatenate([np.full(len(p.faces), ids[p.node][0], dtype=np.int32) for p in parts])
    sem = np.concatenate([np.full(len(p.faces), category_id(p.labels.category), dtype=np.uint8) for p in parts])
    colors = np.concatenate([p.colors for p in parts])
    textures = np.concatenate([p.textures for p in parts])

    scene_extras = {}
    scenes = glb.doc.get("scenes", [])
    if scenes and isinstance(scenes[glb.doc.get("scene", 0)].get("extras"), dict):
        scene_extras = scenes[glb.doc.get("scene", 0)]["extras"].get("objnav", {}) or {}
    side_path = path.with_suffix(".json")
    if side_path.is_file():
        layout = read_sidecar(side_path, path, vertices, faces, inst, instance_category)
        objects, rooms, doors = layout.objects, layout.rooms, layout.doors
        name, floor_height, metadata = layout.name, layout.floor_height, layout.metadata
    else:
        objects = objects_from_faces(vertices, faces, inst, instance_category)
        rooms, doors, metadata = [], [], {}
        name = str(scene_extras.get("name", path.stem))
        fh = scene_extras.get("floor_height")
        floor_height = float(fh) if isinstance(fh, (int, float)) else estimate_floor_height(vertices, faces, sem)
    return Scene(
        name=name, vertices=vertices, faces=faces, face_colors=colors, face_semantic=sem, face_instance=inst,
        objects=objects, rooms=rooms, doors=doors, floor_height=floor_height, metadata=metadata, face_texture=textures,
    )
