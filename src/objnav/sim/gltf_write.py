"""Writing a :class:`Scene` as a glTF document: one labelled node and mesh per instance.

See :mod:`objnav.sim.gltf_io` for the file layout; this module only builds the JSON
document and the binary buffer (positions, indices, exact face colours).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from objnav.sim.categories import CATEGORIES, VOID
from objnav.sim.glb import (
    COMPONENT_FLOAT,
    COMPONENT_UBYTE,
    COMPONENT_UINT,
    TARGET_ARRAY_BUFFER,
    TARGET_ELEMENT_ARRAY_BUFFER,
    srgb_to_linear,
)
from objnav.sim.scene import Scene

MAX_COLOR_RUNS = 16  # more colour runs than this in one instance: exact colours in an accessor
FACE_COLORS_KEY = "objnav_face_colors"  # mesh extras: accessor of exact per-face sRGB bytes
FACE_TEXTURES_KEY = "objnav_face_textures"  # mesh extras: accessor of per-face texture ids (bytes)
GENERATOR = "objnav gltf_io"
MODE_TRIANGLES = 4


def node_name(category: str, instance_id: int) -> str:
    return f"{category.replace(' ', '_')}_{instance_id}"


# ----------------------------------------------------------------------------- writing


def _color_runs(colors: np.ndarray) -> list[tuple[tuple[int, int, int], np.ndarray]] | None:
    """(colour, face positions) per run of equal colours; None when there are too many runs."""
    change = np.flatnonzero(np.any(colors[1:] != colors[:-1], axis=1)) + 1
    if len(change) + 1 > MAX_COLOR_RUNS:
        return None
    bounds = np.concatenate([[0], change, [len(colors)]])
    return [(tuple(int(v) for v in colors[a]), np.arange(a, b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _modal_color(colors: np.ndarray) -> tuple[int, int, int]:
    uniq, counts = np.unique(colors, axis=0, return_counts=True)
    return tuple(int(v) for v in uniq[int(np.argmax(counts))])


class _Writer:
    """Accumulates accessors into three buffer views: positions, indices, face colours."""

    def __init__(self) -> None:
        self.chunks: list[list[bytes]] = [[], [], []]
        self.sizes = [0, 0, 0]
        self.accessors: list[dict[str, Any]] = []
        self.materials: list[dict[str, Any]] = []
        self.material_of: dict[tuple[int, int, int], int] = {}

    def accessor(self, view: int, data: np.ndarray, ctype: int, atype: str, count: int, **extra: Any) -> int:
        self.accessors.append({"bufferView": view, "byteOffset": self.sizes[view], "componentType": ctype,
                               "count": count, "type": atype, **extra})
        self.chunks[view].append(data.tobytes())
        self.sizes[view] += data.nbytes
        return len(self.accessors) - 1

    def material(self, color: tuple[int, int, int]) -> int:
        if color not in self.material_of:
            lin = srgb_to_linear(np.array(color)).tolist()
            self.material_of[color] = len(self.materials)
            self.materials.append(
                {"name": "rgb_%02x%02x%02x" % color, "doubleSided": True,
                 "pbrMetallicRoughness": {"baseColorFactor": [*lin, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}}
            )
        return self.material_of[color]

    def mesh(self, name: str, labels: dict[str, Any], vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray,
             textures: np.ndarray) -> dict[str, Any]:
        """One mesh: shared vertices; a primitive per colour run, or one primitive plus exact face colours."""
        used, local = np.unique(faces, return_inverse=True)
        local = local.reshape(-1, 3).astype(np.uint32)
        v = vertices[used]
        pos = np.ascontiguousarray(np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1), dtype=np.float32)
        a_pos = self.accessor(0, pos, COMPONENT_FLOAT, "VEC3", len(pos),
                              min=pos.min(axis=0).tolist(), max=pos.max(axis=0).tolist())
        extras = dict(labels)
        runs = _color_runs(colors)
        if runs is None:  # e.g. per-face jitter: viewers get the commonest colour, we the exact ones
            runs = [(_modal_color(colors), np.arange(len(colors)))]
            extras[FACE_COLORS_KEY] = self.accessor(2, np.ascontiguousarray(colors, dtype=np.uint8),
                                                    COMPONENT_UBYTE, "VEC3", len(colors))
        if textures.any():  # procedural texture kinds (objnav.sim.textures), ignored by other readers
            extras[FACE_TEXTURES_KEY] = self.accessor(2, np.ascontiguousarray(textures, dtype=np.uint8),
                                                      COMPONENT_UBYTE, "SCALAR", len(textures))
        primitives = []
        for color, which in runs:
            tri = np.ascontiguousarray(local[which])
            a_idx = self.accessor(1, tri, COMPONENT_UINT, "SCALAR", tri.size)
            primitives.append({"attributes": {"POSITION": a_pos}, "indices": a_idx,
                               "material": self.material(color), "mode": MODE_TRIANGLES})
        return {"name": name, "primitives": primitives, "extras": extras}

    def blob_and_views(self) -> tuple[bytes, list[dict[str, Any]]]:
        blobs, views, offset = [], [], 0
        for i, (chunks, target) in enumerate(zip(self.chunks, (TARGET_ARRAY_BUFFER, TARGET_ELEMENT_ARRAY_BUFFER, None))):
            data = b"".join(chunks)
            data += b"\0" * (-len(data) % 4)
            view = {"buffer": 0, "byteOffset": offset, "byteLength": self.sizes[i]}
            if target is not None:
                view["target"] = target
            if self.sizes[i] or i < 2:
                views.append(view)
            blobs.append(data)
            offset += len(data)
        return b"".join(blobs), views


def scene_to_gltf(scene: Scene) -> tuple[dict[str, Any], bytes, dict[int, tuple[str, str]]]:
    inst = scene.face_instance
    if len(inst) == 0:
        raise ValueError(f"scene '{scene.name}' has no triangles to save")
    order = np.argsort(inst, kind="stable")
    ids, first = np.unique(inst, return_index=True)
    cuts = np.searchsorted(inst[order], ids)
    groups = dict(zip(ids.tolist(), np.split(order, cuts[1:])))
    writer = _Writer()
    meshes, nodes, table = [], [], {}
    for iid in ids[np.argsort(first)].tolist():
        fidx = groups[iid]
        sem = np.unique(scene.face_semantic[fidx])
        if len(sem) != 1 or CATEGORIES[sem[0]] == VOID:
            labels = ", ".join(CATEGORIES[s] for s in sem)
            raise ValueError(f"scene '{scene.name}': instance {iid} must have one non-void category, has {labels}")
        if iid <= 0:
            raise ValueError(f"scene '{scene.name}': instance id {iid} is reserved (ids start at 1)")
        category = CATEGORIES[sem[0]]
        name = node_name(category, int(iid))
        labels = {"category": category, "instance_id": int(iid)}
        table[int(iid)] = (category, name)
        meshes.append(writer.mesh(name, labels, scene.vertices, scene.faces[fidx], scene.face_colors[fidx],
                                  scene.face_texture[fidx]))
        nodes.append({"name": name, "mesh": len(meshes) - 1, "extras": dict(labels)})
    blob, views = writer.blob_and_views()
    doc = {
        "asset": {"version": "2.0", "generator": GENERATOR},
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": list(range(len(nodes))),
                    "extras": {"objnav": {"name": scene.name, "floor_height": float(scene.floor_height)}}}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": writer.materials,
        "accessors": writer.accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    return doc, blob, table
