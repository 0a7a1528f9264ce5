"""HM3D-Semantics scenes as released for habitat-sim, read without habitat-sim.

A scene ``<name>`` is a folder holding (habitat-sim's ``DATASETS.md``):

- ``<name>.basis.glb`` (Basis-compressed textures) or ``<name>.glb``: the render mesh;
- ``<name>.semantic.glb``: the same surfaces, each vertex coloured with its instance's
  colour (``COLOR_0``; glTF stores it linear, habitat-sim converts it to 8-bit sRGB before
  the lookup, and so do we). A primitive without ``COLOR_0`` takes its material's
  ``baseColorFactor`` (per-face colours by primitive);
- ``<name>.semantic.txt``: a header line containing ``HM3D Semantic Annotations``, then one
  line per instance ``<id>,<hex RRGGBB>,"<name>",<region id>`` (the name is quoted and may
  hold commas), as habitat-sim's ``HM3DSemanticScene.cpp`` parses it.

A face's instance is its vertices' colour (the colour two of its three vertices share,
else the first's) looked up in the table; colours not in the table are habitat-sim's
instance 0, "unknown", which here becomes one fresh ``other`` instance (objnav keeps id 0
for "no hit"). Names go through the ``hm3d`` category map (or the one given). The frame:
HM3D's glbs are Z up (its ``scene_dataset_config`` says up +Z, front +Y, and habitat-sim
takes any glb without one as Z up), so by default file coordinates are world coordinates.

RGB: the semantic mesh's colours are ids, not appearance. Face colours come from the render
mesh when its surfaces carry vertex colours, material colours or PNG/JPEG textures
(nearest face centre); HM3D's own render meshes are textured with Basis Universal, which
objnav does not decode, so those scenes render in flat per-category colours. Depth, semantics and
instances are exact either way.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from objnav.sim.categories import OTHER, category_id
from objnav.sim.category_map import CategoryNameMap, load_category_map
from objnav.sim.glb import Glb, SceneFileError, linear_to_srgb, read_glb, srgb_to_linear, walk_nodes
from objnav.sim.gltf_io import MODE_FAN, MODE_STRIP, estimate_floor_height, primitive_faces
from objnav.sim.gltf_labels import NodeLabels, warn_unknown
from objnav.sim.gltf_textures import texture_face_linear
from objnav.sim.gltf_write import MODE_TRIANGLES
from objnav.sim.scene import Scene, objects_from_faces
from objnav.sim.scene_frame import FrameError, SceneFrame, scene_frame

SEMANTIC_GLB = ".semantic.glb"
SEMANTIC_TXT = ".semantic.txt"
BASIS_GLB = ".basis.glb"
HEADER_MARK = "HM3D Semantic Annotations"
DEFAULT_MAP = "hm3d"
HM3D_UP_AXIS = "z"
_LINE = re.compile(r'^\s*(-?\d+)\s*,\s*#?([0-9A-Fa-f]{6})\s*,\s*"(.*)"\s*,\s*(-?\d+)\s*$')


@dataclass(frozen=True)
class SemanticEntry:
    """One line of ``<scene>.semantic.txt``."""

    instance_id: int
    color: int  # 0xRRGGBB, sRGB bytes
    name: str
    region: int


@dataclass(frozen=True)
class Hm3dFiles:
    """The files of one HM3D-Semantics scene."""

    render: Path | None
    semantic_glb: Path
    semantic_txt: Path


def scene_stem(path: Path) -> str:
    """``TEEsavR23oF`` for ``TEEsavR23oF.basis.glb``, ``.glb`` or ``.semantic.glb``."""
    name = Path(path).name
    for suffix in (SEMANTIC_GLB, BASIS_GLB, ".glb"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return Path(path).stem


def hm3d_files(path: Path) -> Hm3dFiles | None:
    """The scene's HM3D files when ``path`` (any of its glbs) has a semantic mesh and table beside it."""
    path = Path(path)
    stem = scene_stem(path)
    sem_glb = path.with_name(stem + SEMANTIC_GLB)
    sem_txt = path.with_name(stem + SEMANTIC_TXT)
    if not (sem_glb.is_file() and sem_txt.is_file()):
        return None
    render = next((p for p in (path.with_name(stem + BASIS_GLB), path.with_name(stem + ".glb")) if p.is_file()), None)
    return Hm3dFiles(render, sem_glb, sem_txt)


def read_semantic_txt(path: Path) -> list[SemanticEntry]:
    """Parse the instance table; every error names the file and the line."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise SceneFileError(f"{path}: cannot read the semantic table: {err}") from None
    if not lines or HEADER_MARK not in lines[0]:
        raise SceneFileError(f"{path}: line 1: header must contain '{HEADER_MARK}'")
    out, seen_ids, seen_colors = [], set(), {}
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        m = _LINE.match(line)
        if m is None:
            raise SceneFileError(f'{path}: line {n}: expected <id>,<hex colour>,"<name>",<region>, got {line!r}')
        iid, color, name, region = int(m[1]), int(m[2], 16), m[3], int(m[4])
        if iid < 1 or iid in seen_ids:
            raise SceneFileError(f"{path}: line {n}: instance id {iid} must be >= 1 and unique")
        if color in seen_colors:
            raise SceneFileError(f"{path}: line {n}: colour {m[2]} is also instance {seen_colors[color]}'s")
        seen_ids.add(iid)
        seen_colors[color] = iid
        out.append(SemanticEntry(iid, color, name, region))
    if not out:
        raise SceneFileError(f"{path}: no instances listed (no labels at all)")
    return out


@dataclass
class _Mesh:
    vertices: np.ndarray  # (V, 3) float32 world
    faces: np.ndarray  # (F, 3) int64
    vertex_rgb: np.ndarray | None  # (V, 3) uint8 sRGB, per vertex
    face_rgb: np.ndarray | None  # (F, 3) uint8 sRGB, per face (material colour)
    textured: bool


def _material(glb: Glb, prim: dict[str, Any], where: str) -> tuple[np.ndarray | None, bool]:
    if "material" not in prim:
        return None, False
    pbr = glb.item("materials", prim["material"], where).get("pbrMetallicRoughness", {})
    bcf = pbr.get("baseColorFactor")
    factor = None
    if isinstance(bcf, list) and len(bcf) == 4:
        factor = linear_to_srgb(np.asarray(bcf[:3], dtype=np.float64))
    return factor, "baseColorTexture" in pbr


def _read_meshes(glb: Glb, frame: SceneFrame) -> list[_Mesh]:
    out = []
    for i, matrix in walk_nodes(glb):
        node = glb.doc["nodes"][i]
        if "mesh" not in node:
            continue
        mesh = glb.item("meshes", node["mesh"], f"node {i}")
        mirrored = np.linalg.det(matrix[:3, :3]) < 0
        for p, prim in enumerate(mesh.get("primitives", [])):
            where = f"node {i} mesh {node['mesh']} primitive {p}"
            if prim.get("mode", MODE_TRIANGLES) not in (MODE_TRIANGLES, MODE_STRIP, MODE_FAN):
                continue
            if "POSITION" not in prim.get("attributes", {}):
                raise glb.error(f"{where} has no POSITION attribute")
            pos = glb.accessor(prim["attributes"]["POSITION"], f"{where} POSITION").astype(np.float64)
            if pos.shape[1] != 3 or not np.isfinite(pos).all():
                raise glb.error(f"{where}: POSITION must be finite float VEC3")
            tri = primitive_faces(glb, prim, len(pos), where)
            world = frame.apply(pos @ matrix[:3, :3].T + matrix[:3, 3]).astype(np.float32)
            vrgb = None
            if "COLOR_0" in prim["attributes"]:
                col = glb.accessor(prim["attributes"]["COLOR_0"], f"{where} COLOR_0")
                if len(col) != len(pos) or col.shape[1] not in (3, 4):
                    raise glb.error(f"{where}: COLOR_0 has {len(col)} x {col.shape[1]} values for {len(pos)} vertices")
                if col.dtype.kind in "iu":
                    col = col / float(np.iinfo(col.dtype).max)
                vrgb = linear_to_srgb(col[:, :3].astype(np.float64))
            factor, textured = _material(glb, prim, where)
            frgb = None if factor is None else np.broadcast_to(factor, (len(tri), 3)).copy()
            if textured:  # a PNG/JPEG texture is decoded; Basis is not
                lin = texture_face_linear(glb, prim, glb.item("materials", prim["material"], where), tri, where)
                if lin is not None:
                    scale = 1.0 if factor is None else srgb_to_linear(factor)
                    frgb, textured = linear_to_srgb(lin * scale), False
            out.append(_Mesh(world, tri[:, [0, 2, 1]] if mirrored else tri, vrgb, frgb, textured))
    return out


def _concat(meshes: list[_Mesh], path: Path) -> tuple[np.ndarray, np.ndarray, list[_Mesh]]:
    kept = [m for m in meshes if len(m.faces)]
    if not kept:
        raise SceneFileError(f"{path}: no triangles (no node with a mesh reached from the scene)")
    offsets = np.cumsum([0] + [len(m.vertices) for m in kept[:-1]])
    vertices = np.concatenate([m.vertices for m in kept])
    faces = np.concatenate([m.faces + o for m, o in zip(kept, offsets)])
    return vertices, faces, kept


def _face_colors(meshes: list[_Mesh], path: Path) -> np.ndarray:
    """(F, 3) sRGB colour per face that encodes its instance (see the module docstring)."""
    out = []
    for m in meshes:
        if m.vertex_rgb is not None:
            c = m.vertex_rgb[m.faces]  # (F, 3 vertices, 3)
            same01 = (c[:, 0] == c[:, 1]).all(axis=1)
            same12 = (c[:, 1] == c[:, 2]).all(axis=1)
            same02 = (c[:, 0] == c[:, 2]).all(axis=1)
            out.append(np.where((same12 & ~same01 & ~same02)[:, None], c[:, 1], c[:, 0]))
        elif m.face_rgb is not None and not m.textured:
            out.append(m.face_rgb)
        else:
            raise SceneFileError(f"{path}: a primitive has neither vertex colours (COLOR_0) nor a plain material "
                                 "colour; texture-encoded semantic meshes are not supported")
    return np.concatenate(out).astype(np.uint8)


def _render_colors(render: Path | None, frame: SceneFrame, centres: np.ndarray) -> np.ndarray | None:
    """Appearance per semantic face from the render mesh, when it carries colours we can read."""
    if render is None:
        return None
    meshes = [m for m in _read_meshes(read_glb(render), frame) if len(m.faces)]
    usable = [m for m in meshes if m.vertex_rgb is not None or (m.face_rgb is not None and not m.textured)]
    if not usable:
        return None
    cents, cols = [], []
    for m in usable:
        cents.append(m.vertices[m.faces].astype(np.float64).mean(axis=1))
        if m.vertex_rgb is not None:
            cols.append(m.vertex_rgb[m.faces].astype(np.float64).mean(axis=1).round().astype(np.uint8))
        else:
            cols.append(m.face_rgb)
    _, nearest = cKDTree(np.concatenate(cents)).query(centres)
    return np.concatenate(cols)[nearest]


def load_hm3d_scene(path: Path, up_axis: str | SceneFrame | None = None,
                    category_map: CategoryNameMap | None = None, scenes_dir: Path | None = None) -> Scene:
    """Read an HM3D-Semantics scene (``path``: any of its glbs) into a Z-up :class:`Scene`."""
    files = hm3d_files(path)
    if files is None:
        raise SceneFileError(f"{path}: not an HM3D-Semantics scene (needs {scene_stem(path)}{SEMANTIC_GLB} "
                             f"and {scene_stem(path)}{SEMANTIC_TXT} beside it)")
    names = category_map or load_category_map(DEFAULT_MAP)
    entries = read_semantic_txt(files.semantic_txt)
    glb = read_glb(files.semantic_glb)
    try:
        frame = scene_frame(files.semantic_glb, glb.doc, up_axis, scenes_dir, default=HM3D_UP_AXIS)
    except FrameError as err:
        raise SceneFileError(str(err)) from None
    vertices, faces, meshes = _concat(_read_meshes(glb, frame), files.semantic_glb)
    rgb = _face_colors(meshes, files.semantic_glb)
    code = (rgb[:, 0].astype(np.int64) << 16) | (rgb[:, 1].astype(np.int64) << 8) | rgb[:, 2]
    table = np.array(sorted((e.color, e.instance_id) for e in entries), dtype=np.int64)
    pos = np.searchsorted(table[:, 0], code).clip(0, len(table) - 1)
    unknown_id = int(table[:, 1].max()) + 1
    inst = np.where(table[pos, 0] == code, table[pos, 1], unknown_id).astype(np.int32)
    present = np.unique(inst).tolist()
    labels = {e.instance_id: NodeLabels(e.name, names.category(e.name), e.instance_id, e.instance_id) for e in entries}
    warn_unknown(files.semantic_txt, [labels[i] for i in present if i in labels])
    instance_category = {i: labels[i].category if i in labels else OTHER for i in present}
    lut = np.zeros(unknown_id + 1, dtype=np.uint8)
    for i, c in instance_category.items():
        lut[i] = category_id(c)
    face_sem = lut[inst]
    centres = vertices[faces].astype(np.float64).mean(axis=1)
    colors = _render_colors(files.render, frame, centres)
    if colors is None:
        from objnav.sim.pictures import semantic_palette

        colors = semantic_palette()[face_sem]
    rooms = {e.instance_id: e.region for e in entries}
    objects = objects_from_faces(vertices, faces, inst, instance_category, rooms)
    return Scene(
        name=scene_stem(path), vertices=vertices, faces=faces.astype(np.int32), face_colors=colors,
        face_semantic=face_sem, face_instance=inst, objects=objects,
        floor_height=estimate_floor_height(vertices, faces, face_sem),
        metadata={"format": "hm3d-semantics", "rgb": "render mesh colours" if files.render and colors is not None
                  else "category colours"},
    )
