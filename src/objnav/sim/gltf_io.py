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

:func:`load_scene` reads any glb whose mesh nodes carry such labels (node extras first,
mesh extras as fallback): node transforms through the hierarchy, indexed or plain
triangle lists, strips and fans, ``COLOR_0`` times ``baseColorFactor``. Points and lines
are ignored. Round trips of files written here are exact (float32 geometry, colours,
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
from objnav.sim.categories import CATEGORIES, VOID, category_id
from objnav.sim.glb import Glb, SceneFileError, linear_to_srgb, read_glb, srgb_to_linear, walk_nodes, write_glb
from objnav.sim.gltf_write import FACE_COLORS_KEY, FACE_TEXTURES_KEY, MAX_COLOR_RUNS, MODE_TRIANGLES, node_name, scene_to_gltf
from objnav.sim.scene import Scene, objects_from_faces
from objnav.sim.sidecar import read_sidecar, sidecar_dict

__all__ = ["SceneFileError", "save_scene", "load_scene", "srgb_to_linear", "linear_to_srgb", "node_name", "MAX_COLOR_RUNS"]

DEFAULT_GREY = (128, 128, 128)
UP_AXES = ("y", "z")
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
    category: str
    instance_id: int | None
    vertices: np.ndarray  # (V, 3) float32, world frame
    faces: np.ndarray  # (F, 3) int32
    colors: np.ndarray  # (F, 3) uint8
    textures: np.ndarray  # (F,) uint8 texture ids (0 = plain)


def _labels(glb: Glb, i: int, node: dict[str, Any], mesh: dict[str, Any]) -> tuple[str, int | None]:
    labels: dict[str, Any] = {}
    for extras in (mesh.get("extras"), node.get("extras")):
        if isinstance(extras, dict):
            labels.update(extras)
    where = f"node {i} ('{node.get('name', '')}')"
    category = labels.get("category")
    if category is None:
        raise glb.error(f"{where} has a mesh but no 'category' label in its extras or its mesh's extras")
    if not isinstance(category, str) or category not in CATEGORIES or category == VOID:
        raise glb.error(f"{where}: unknown category {category!r} (known: {', '.join(CATEGORIES[1:])})")
    iid = labels.get("instance_id")
    if iid is not None:
        if isinstance(iid, bool) or not isinstance(iid, (int, float)) or iid != int(iid) or int(iid) < 1:
            raise glb.error(f"{where}: instance_id must be an integer >= 1, got {iid!r}")
        iid = int(iid)
    return category, iid


def _primitive_faces(glb: Glb, prim: dict[str, Any], nverts: int, where: str) -> np.ndarray:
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
    factor = None
    if "material" in prim:
        mat = glb.item("materials", prim["material"], where)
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
        return linear_to_srgb(lin * (1.0 if factor is None else factor))
    if factor is not None:
        return np.broadcast_to(linear_to_srgb(factor), (len(faces), 3)).copy()
    return np.broadcast_to(np.array(DEFAULT_GREY, dtype=np.uint8), (len(faces), 3)).copy()


def _to_world(vertices: np.ndarray, matrix: np.ndarray, up_axis: str) -> np.ndarray:
    v = vertices.astype(np.float64)
    if not np.array_equal(matrix, np.eye(4)):
        v = v @ matrix[:3, :3].T + matrix[:3, 3]
    if up_axis == "y":
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    return v.astype(np.float32)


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


def _read_parts(glb: Glb, up_axis: str) -> list[_Part]:
    parts = []
    for i, matrix in walk_nodes(glb):
        node = glb.doc["nodes"][i]
        if "mesh" not in node:
            continue
        where = f"node {i} ('{node.get('name', '')}') mesh {node['mesh']}"
        mesh = glb.item("meshes", node["mesh"], f"node {i}")
        category, iid = _labels(glb, i, node, mesh)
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
            tri = _primitive_faces(glb, prim, len(pos), pwhere)
            colors.append(_primitive_colors(glb, prim, tri, len(pos), pwhere))
            if a_pos not in offset_of:
                offset_of[a_pos] = count
                verts.append(_to_world(pos, matrix, up_axis))
                count += len(pos)
            faces.append((tri[:, [0, 2, 1]] if mirrored else tri) + offset_of[a_pos])
        if not verts:
            continue
        face_arr = np.concatenate(faces).astype(np.int32)
        exact = _face_bytes(glb, mesh, FACE_COLORS_KEY, (len(face_arr), 3), where)
        textures = _face_bytes(glb, mesh, FACE_TEXTURES_KEY, (len(face_arr),), where)
        parts.append(_Part(i, str(node.get("name", f"node_{i}")), category, iid, np.concatenate(verts), face_arr,
                           np.concatenate(colors) if exact is None else exact,
                           np.zeros(len(face_arr), np.uint8) if textures is None else textures))
    return parts


def _assign_ids(glb: Glb, parts: list[_Part]) -> dict[int, str]:
    """Give unlabelled parts fresh ids; parts sharing an id must share a category."""
    category_of: dict[int, str] = {}
    node_of: dict[int, int] = {}
    for part in parts:
        if part.instance_id is None:
            continue
        known = category_of.setdefault(part.instance_id, part.category)
        if known != part.category:
            raise glb.error(
                f"instance_id {part.instance_id} is '{known}' in node {node_of[part.instance_id]} "
                f"but '{part.category}' in node {part.node} ('{part.name}')"
            )
        node_of.setdefault(part.instance_id, part.node)
    next_id = max(category_of, default=0) + 1
    for part in parts:
        if part.instance_id is None:
            part.instance_id = next_id
            category_of[next_id] = part.category
            next_id += 1
    return category_of


def _estimate_floor_height(vertices: np.ndarray, faces: np.ndarray, semantic: np.ndarray) -> float:
    """Median height of the 'floor' triangles, else the lowest vertex (external scans)."""
    floor = faces[semantic == category_id("floor")]
    if len(floor):
        return float(np.median(vertices[floor.reshape(-1), 2]))
    return float(vertices[:, 2].min())


def load_scene(path: Path, up_axis: str = "y") -> Scene:
    """Read a labelled glb (and its sidecar when present) into a Z-up :class:`Scene`.

    ``up_axis`` is the file's up direction: "y" for standard glTF, "z" for Z-up scans.
    Without a sidecar, rooms and doors are empty and objects come from the labels.
    """
    if up_axis not in UP_AXES:
        raise ValueError(f"up_axis must be one of {UP_AXES}, got {up_axis!r}")
    path = Path(path)
    glb = read_glb(path)
    parts = _read_parts(glb, up_axis)
    if not parts or sum(len(p.faces) for p in parts) == 0:
        raise glb.error("no labelled triangles (no node with a mesh reached from the scene)")
    instance_category = _assign_ids(glb, parts)
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    vertices = np.concatenate([p.vertices for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets)])
    inst = np.concatenate([np.full(len(p.faces), p.instance_id, dtype=np.int32) for p in parts])
    sem = np.concatenate([np.full(len(p.faces), category_id(p.category), dtype=np.uint8) for p in parts])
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
        floor_height = float(fh) if isinstance(fh, (int, float)) else _estimate_floor_height(vertices, faces, sem)
    return Scene(
        name=name, vertices=vertices, faces=faces, face_colors=colors, face_semantic=sem, face_instance=inst,
        objects=objects, rooms=rooms, doors=doors, floor_height=floor_height, metadata=metadata, face_texture=textures,
    )
